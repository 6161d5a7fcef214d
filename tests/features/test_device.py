"""The bands' own errors fitted from readings at rest, against the simulator's true device."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.data.schema import BANDS, IMU_CHANNELS
from imureach.errors import InputError
from imureach.features.device import (
    GRAVITY_M_S2,
    MIN_QUIET_SAMPLES,
    BandCalibration,
    DeviceCalibration,
    fit_device,
    quiet_mask,
)
from imureach.sim.config import SimulatorConfig
from imureach.sim.simulator import run_simulation, to_dataset


@pytest.fixture(scope="module")
def campaign():
    simulation = run_simulation(SimulatorConfig())
    dataset = to_dataset(simulation)
    return simulation, dataset.imu("train").astype(np.float64), dataset.imu("test").astype(np.float64)


def _block(imu: np.ndarray, band: str, sensor: str) -> np.ndarray:
    start = IMU_CHANNELS.index(f"{band}_{sensor}_x")
    return imu[..., start:start + 3]


def test_corrected_readings_at_rest_read_gravity_and_one_field(campaign):
    """On test reaches it never saw: at rest the corrected accelerometer reads g and the corrected field
    has one norm and one angle to gravity (the dip), far tighter than the raw readings."""
    _, train, test = campaign
    device = fit_device(train)
    quiet = quiet_mask(test)
    corrected = device.correct(test)[quiet]
    raw = test[quiet]
    off_g = lambda accel: np.median(np.abs(np.linalg.norm(accel, axis=1) / GRAVITY_M_S2 - 1.0))  # noqa: E731
    for band in BANDS:
        accel, mag = _block(corrected, band, "accel"), _block(corrected, band, "mag")
        # the rest samples hold the hand's tremor and the slowest moves: 0.3 % off g, raw 0.7 to 1.5 %
        assert off_g(accel) < 0.004 and off_g(accel) < 0.5 * off_g(_block(raw, band, "accel"))
        norm = np.linalg.norm(mag, axis=1)
        assert np.std(norm) / np.mean(norm) < 0.02
        raw_norm = np.linalg.norm(_block(raw, band, "mag"), axis=1)
        assert np.std(norm) / np.mean(norm) < 0.5 * np.std(raw_norm) / np.mean(raw_norm)
        dip = _dip_spread_deg(accel, mag)
        assert dip < 1.5 and dip < 0.5 * _dip_spread_deg(_block(raw, band, "accel"), _block(raw, band, "mag"))


def _dip_spread_deg(accel: np.ndarray, mag: np.ndarray) -> float:
    cosine = np.sum(accel * mag, axis=1) / (np.linalg.norm(accel, axis=1) * np.linalg.norm(mag, axis=1))
    return float(np.std(np.degrees(np.arccos(cosine))))


def test_hard_iron_and_gyroscope_offset_within_tolerance_of_the_truth(campaign):
    simulation, train, _ = campaign
    device = fit_device(train)
    for band in BANDS:
        truth, fitted = simulation.device[band], device.bands[band]
        assert np.abs(fitted.mag_centre_uT - truth.hard_iron_uT).max() < 2.5  # of offsets N(0, 15 uT)
        # the gyroscope at rest also reads each session's turn-on offset (0.2 deg/s) and tremor
        assert np.degrees(np.abs(fitted.gyro_offset_rad_s - truth.gyro_offset_rad_s)).max() < 0.3


def test_round_trip_and_identity():
    rng = np.random.default_rng(0)
    band = BandCalibration(rng.normal(size=3), rng.normal(size=3), 1 + 0.01 * rng.normal(size=3), rng.normal(size=3),
                           np.eye(3) + 0.01 * rng.normal(size=(3, 3)))
    device = DeviceCalibration({"wrist": band, "upper_arm": BandCalibration.identity()})
    back = DeviceCalibration.from_vector(device.to_vector())
    samples = rng.normal(size=(5, 18))
    np.testing.assert_array_equal(back.correct(samples), device.correct(samples))
    identity = DeviceCalibration({name: BandCalibration.identity() for name in BANDS})
    np.testing.assert_array_equal(identity.correct(samples), samples)
    with pytest.raises(InputError, match="a device calibration is 42 numbers, got 41"):
        DeviceCalibration.from_vector(np.zeros(41))


def test_too_few_samples_at_rest_are_refused(campaign):
    _, train, _ = campaign
    moving = train[:, :, :].copy()
    for band in BANDS:
        start = IMU_CHANNELS.index(f"{band}_gyro_x")
        moving[..., start] += 1.0  # 57 deg/s everywhere: never at rest
    with pytest.raises(InputError) as error:
        fit_device(moving[:3])
    assert str(error.value) == (
        f"the device's calibration needs at least {MIN_QUIET_SAMPLES} samples at rest (both bands turning slower "
        "than 10 deg/s), got 0: record more reaches (each begins and ends at rest)")


@pytest.mark.parametrize("damage", ["zeros", "nan"])
def test_a_damaged_calibration_vector_is_refused(damage: str) -> None:
    values = DeviceCalibration({band: BandCalibration.identity() for band in BANDS}).to_vector()
    values = np.zeros_like(values) if damage == "zeros" else np.where(np.arange(values.size) == 4, np.nan, values)
    with pytest.raises(InputError) as error:
        DeviceCalibration.from_vector(values)
    assert str(error.value) == (
        "a band's calibration is damaged (numbers not finite, an accelerometer scale <= 0 or a singular magnetometer "
        "matrix): the checkpoint's device_calibration was not written by imureach's training; retrain the model")
