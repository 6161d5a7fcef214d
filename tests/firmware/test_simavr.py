"""The built firmware, run on a simulated ATmega328P (simavr) with two simulated MPU-9250s (and
their AK8963s) on its I2C bus: what it sends over the UART decodes to exactly the readings the
sensors held, in SI units, with the factory sensitivity adjustment applied, at 60 Hz.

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

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware"
COMPILER = shutil.which("cc") or shutil.which("gcc")
SIMAVR_HEADER = Path("/usr/include/simavr/sim_avr.h")
# the simulated AK8963s' fuse ROM (band_simavr.c), per IMU
ASA = {0x68: (0xB0, 0xA4, 0x96), 0x69: (0x71, 0x80, 0xC3)}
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


def run_firmware(harness: Path, firmware: Path, tmp_path: Path, seconds: float = 1.0) -> tuple[bytes, dict]:
    truth, uart = tmp_path / "truth.txt", tmp_path / "uart.bin"
    subprocess.run([str(harness), str(firmware), str(seconds), str(truth), str(uart)], check=True, capture_output=True)
    readings: dict[int, list[list[int]]] = {0x68: [], 0x69: []}
    for line in truth.read_text().splitlines():
        address, _, *raw = (int(v) for v in line.split())
        readings[address].append(raw)
    return uart.read_bytes(), {a: np.array(r) for a, r in readings.items()}


def expected_si(raw: np.ndarray, address: int) -> np.ndarray:
    """(N, 9) gyro, accel, mag in SI units and the accelerometer's axes, from (N, 9) raw counts."""
    gyro, accel, mag = raw[:, 0:3], raw[:, 3:6], raw[:, 6:9]
    ut_per_lsb = 0.15 * ((np.array(ASA[address]) - 128) / 256.0 + 1.0)  # AK8963 datasheet 8.3.11
    mag_ut = mag * ut_per_lsb
    remapped = np.stack([mag_ut[:, 1], mag_ut[:, 0], -mag_ut[:, 2]], axis=1)  # AK8963 axes -> accelerometer's
    return np.concatenate([gyro * GYRO_RAD_S_PER_LSB, accel * ACCEL_M_S2_PER_LSB, remapped], axis=1)


def test_framed_firmware_sends_the_sensors_readings(harness: Path, tmp_path: Path) -> None:
    uart, readings = run_firmware(harness, elf("build-uno"), tmp_path)
    samples = list(make_decoder("framed").feed(uart, 0.0))
    assert len(samples) >= 30  # 1 s, less the sensors' start-up
    values = np.array([s.values for s in samples], dtype=np.float64)
    for band, address in enumerate((0x68, 0x69)):
        want = expected_si(readings[address][:len(samples)], address)
        np.testing.assert_allclose(values[:, 9 * band:9 * band + 9], want, rtol=1e-6, atol=1e-6)
    assert [s.seq for s in samples] == list(range(len(samples)))
    assert all(s.lost_before == 0 for s in samples)
    period = np.diff([s.device_time_s for s in samples])
    np.testing.assert_allclose(period, 1 / 60, atol=2e-4)  # the firmware's 60 Hz schedule, on its own clock


def test_legacy_firmware_sends_the_original_stream(harness: Path, tmp_path: Path) -> None:
    uart, readings = run_firmware(harness, elf("build-uno-legacy"), tmp_path)
    samples = list(make_decoder("legacy").feed(uart, 0.0))  # default units: deg/s, g, mG
    assert len(samples) >= 30
    values = np.array([s.values for s in samples], dtype=np.float64)
    for band, address in enumerate((0x68, 0x69)):
        want = expected_si(readings[address][:len(samples)], address)
        np.testing.assert_allclose(values[:, 9 * band:9 * band + 9], want, rtol=1e-5, atol=1e-5)
