"""The built firmware, run on a simulated ATmega328P (simavr) with simulated MPU-9250s (and their
AK8963s) on its I2C bus: two on the bus itself (the two-band set), or two or three behind a
TCA9548A multiplexer (the torso band the third). What it sends over the UART decodes to exactly
the readings the sensors held, in SI units, with the factory sensitivity adjustment applied, at
60 Hz; a two-band set sends two-band frames, a three-band one three-band frames.

Runs where the firmware has been built (`.ci/build-firmware`, as CI does) and simavr's library
is installed (Debian: libsimavr-dev); skipped elsewhere, saying which is missing."""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from imureach.stream.protocol import make_decoder
from imureach.stream.protocol.framed import encode_frame

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware"
COMPILER = shutil.which("cc") or shutil.which("gcc")
SIMAVR_HEADER = Path("/usr/include/simavr/sim_avr.h")
# the simulated AK8963s' fuse ROM (band_simavr.c), per band: wrist, upper arm, torso
ASA = ((0xB0, 0xA4, 0x96), (0x71, 0x80, 0xC3), (0x9A, 0x7C, 0xA8))
PERIOD_US = 1e6 / 60
GYRO_RAD_S_PER_LSB = math.pi / 180.0 / 16.4
ACCEL_M_S2_PER_LSB = 9.80665 / 2048.0


def elf(variant: str) -> Path:
    path = FIRMWARE / "imureach_band" / variant / "imureach_band_.elf"
    if not path.exists():
        pytest.skip(f"firmware not built ({path.relative_to(FIRMWARE.parent)} missing): run .ci/build-firmware")
    return path


@pytest.fixture(scope="module")
def harness(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if COMPILER is None or not SIMAVR_HEADER.exists():
        pytest.skip("simavr's library is not installed (Debian: apt-get install libsimavr-dev)")
    binary = tmp_path_factory.mktemp("simavr") / "band_simavr"
    subprocess.run([COMPILER, "-O2", "-Wall", "-Werror", "-o", str(binary), str(FIRMWARE / "host" / "band_simavr.c"),
                    f"-I{SIMAVR_HEADER.parent}", "-lsimavr"], check=True)
    return binary


def run_firmware(harness: Path, firmware: Path, tmp_path: Path, seconds: float = 1.0,
                 wiring: str = "direct") -> tuple[bytes, dict[int, np.ndarray], np.ndarray]:
    """The UART's bytes, each band's raw readings ((N, 9) counts) and the timing file ((frames, 3) us)."""
    truth, uart, timing = tmp_path / "truth.txt", tmp_path / "uart.bin", tmp_path / "timing.txt"
    subprocess.run([str(harness), str(firmware), str(seconds), str(truth), str(uart), wiring, str(timing)],
                   check=True, capture_output=True)
    readings: dict[int, list[list[int]]] = {0: [], 1: [], 2: []}
    for line in truth.read_text().splitlines():
        band, _, *raw = (int(v) for v in line.split())
        readings[band].append(raw)
    times = np.loadtxt(timing, ndmin=2).reshape(-1, 3)
    return uart.read_bytes(), {b: np.array(r).reshape(-1, 9) for b, r in readings.items()}, times


def expected_si(raw: np.ndarray, band: int) -> np.ndarray:
    """(N, 9) gyro, accel, mag in SI units and the accelerometer's axes, from (N, 9) raw counts."""
    gyro, accel, mag = raw[:, 0:3], raw[:, 3:6], raw[:, 6:9]
    ut_per_lsb = 0.15 * ((np.array(ASA[band]) - 128) / 256.0 + 1.0)  # AK8963 datasheet 8.3.11
    mag_ut = mag * ut_per_lsb
    remapped = np.stack([mag_ut[:, 1], mag_ut[:, 0], -mag_ut[:, 2]], axis=1)  # AK8963 axes -> accelerometer's
    return np.concatenate([gyro * GYRO_RAD_S_PER_LSB, accel * ACCEL_M_S2_PER_LSB, remapped], axis=1)


def check_arm_bands(samples: list, readings: dict[int, np.ndarray]) -> None:
    values = np.array([s.values for s in samples], dtype=np.float64)
    for band in (0, 1):
        want = expected_si(readings[band][:len(samples)], band)
        np.testing.assert_allclose(values[:, 9 * band:9 * band + 9], want, rtol=1e-6, atol=1e-6)


def check_schedule(samples: list) -> None:
    assert [s.seq for s in samples] == list(range(len(samples)))
    assert all(s.lost_before == 0 for s in samples)
    period = np.diff([s.device_time_s for s in samples])
    np.testing.assert_allclose(period, 1 / 60, atol=2e-4)  # the firmware's 60 Hz schedule, on its own clock


def reencoded(samples: list) -> bytes:
    """The frames the Python encoder writes for these samples: two-band ones where ``torso`` is None."""
    frames = b""
    for s in samples:
        time_us = round(s.device_time_s * 1e6)
        if s.torso is None:
            frames += encode_frame(s.values, s.seq, time_us)
        else:
            present = ~np.isnan(np.concatenate([s.values, s.torso])[::3])  # the simulated values are never NaN
            frames += encode_frame(s.values, s.seq, time_us, int(np.dot(present, 1 << np.arange(9))), s.torso)
    return frames


def framed_run(harness: Path, tmp_path: Path, wiring: str, seconds: float = 1.0):
    uart, readings, timing = run_firmware(harness, elf("build-uno"), tmp_path, seconds, wiring)
    decoder = make_decoder("framed")
    samples = decoder.feed(uart, 0.0)
    assert uart.startswith(reencoded(samples)) and decoder.pending == len(uart) - len(reencoded(samples))
    return decoder, samples, readings, timing


@pytest.mark.parametrize("wiring", ["direct", "mux2"])
def test_framed_firmware_of_two_bands_sends_the_sensors_readings(harness: Path, tmp_path: Path, wiring: str) -> None:
    decoder, samples, readings, _ = framed_run(harness, tmp_path, wiring)
    assert len(samples) >= 30  # 1 s, less the sensors' start-up
    assert all(s.torso is None for s in samples) and decoder.counters["torso_samples"] == 0  # two-band frames
    check_arm_bands(samples, readings)
    check_schedule(samples)


def test_framed_firmware_of_three_bands_sends_all_three(harness: Path, tmp_path: Path) -> None:
    decoder, samples, readings, timing = framed_run(harness, tmp_path, "mux3", seconds=1.3)
    assert len(samples) >= 40 and decoder.counters["torso_samples"] == len(samples)
    assert decoder.blocks == 0x1FF and decoder.counters["torso_missing"] == 0
    check_arm_bands(samples, readings)
    torso = np.array([s.torso for s in samples], dtype=np.float64)
    np.testing.assert_allclose(torso, expected_si(readings[2][:len(samples)], 2), rtol=1e-6, atol=1e-6)
    check_schedule(samples)
    # each sample's reads, encoding and every byte sent fit the 60 Hz period (the first includes the start-up)
    assert (timing[1:, 1] < PERIOD_US).all()


def test_torso_dropping_out_mid_stream_keeps_the_arm_bands(harness: Path, tmp_path: Path) -> None:
    decoder, samples, readings, _ = framed_run(harness, tmp_path, "mux3-dropout", seconds=1.3)
    torso = np.array([s.torso for s in samples], dtype=np.float64)
    missing = np.isnan(torso).all(axis=1)
    assert 4 <= missing.sum() <= 8 and not missing[:5].any() and not missing[-5:].any()  # 0.1 s in mid-stream
    assert not np.isnan(torso[~missing]).any() and decoder.counters["torso_missing"] == missing.sum()
    check_arm_bands(samples, readings)  # every sample, with the torso or without
    np.testing.assert_allclose(torso[~missing], expected_si(readings[2][:(~missing).sum()], 2), rtol=1e-6, atol=1e-6)
    check_schedule(samples)


@pytest.mark.parametrize("wiring", ["direct", "mux3"])
def test_legacy_firmware_sends_the_original_stream(harness: Path, tmp_path: Path, wiring: str) -> None:
    uart, readings, _ = run_firmware(harness, elf("build-uno-legacy"), tmp_path, wiring=wiring)
    samples = list(make_decoder("legacy").feed(uart, 0.0))  # default units: deg/s, g, mG
    assert len(samples) >= 30 and all(s.torso is None for s in samples)  # two bands, with a torso IMU wired or not
    assert len(readings[2]) == 0  # the legacy build does not read the torso
    values = np.array([s.values for s in samples], dtype=np.float64)
    for band in (0, 1):
        want = expected_si(readings[band][:len(samples)], band)
        np.testing.assert_allclose(values[:, 9 * band:9 * band + 9], want, rtol=1e-5, atol=1e-5)
