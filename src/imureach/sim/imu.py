"""The IMU model: where each band sits on its segment, what an ideal sensor measures, and what a
consumer 9-axis part (MPU-9250 class) reports: offsets, scale errors, bias walk, white noise,
hard- and soft-iron distortion, range saturation and 16-bit quantisation.

Sensor outputs are in the sensor frame: gyroscope = angular velocity (rad/s); accelerometer =
specific force, linear acceleration minus gravity (m/s^2, so +9.81 upwards at rest);
magnetometer = Earth field (uT), distorted by the device's iron.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.sim.config import DonningConfig, FieldConfig, ImuConfig
from imureach.sim.rotations import rot_x, rot_y, rot_z, rotation_vector

BAND_NAMES = ("wrist", "upper_arm")

# Nominal mount: sensor x along the segment, sensor z out of the skin along the segment's y.
_NOMINAL_MOUNT = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class Mounts:
    """Per-episode pose of one band's sensor on its segment (constant within a session)."""

    rotation: np.ndarray  # (E, 3, 3) sensor axes in the segment frame
    offset_m: np.ndarray  # (E, 3) sensor position in the segment frame, from the segment's proximal joint


def sample_mounts(
    session: np.ndarray, segment_m: np.ndarray, band: str, config: DonningConfig, rng: np.random.Generator
) -> Mounts:
    """Draw each session's donning of one band: rotation about the segment, tilt, shift along it."""
    sessions, inverse = np.unique(session, return_inverse=True)
    n = len(sessions)
    axial = np.deg2rad(rng.normal(0.0, config.axial_std_deg, n))[inverse]
    tilt_y = np.deg2rad(rng.normal(0.0, config.tilt_std_deg, n))[inverse]
    tilt_z = np.deg2rad(rng.normal(0.0, config.tilt_std_deg, n))[inverse]
    shift = rng.normal(0.0, config.shift_std_m, n)[inverse]
    position, radius = (
        (config.wrist_band_position, config.wrist_band_radius_m)
        if band == "wrist"
        else (config.upper_arm_band_position, config.upper_arm_band_radius_m)
    )
    about_axis = rot_x(axial)
    rotation = about_axis @ rot_y(tilt_y) @ rot_z(tilt_z) @ _NOMINAL_MOUNT
    outward = about_axis @ np.array([0.0, 1.0, 0.0])
    along = np.stack([position * segment_m + shift, np.zeros(len(shift)), np.zeros(len(shift))], axis=1)
    return Mounts(rotation=rotation, offset_m=along + radius * outward)


def earth_field_uT(config: FieldConfig) -> np.ndarray:
    """(3,) Earth magnetic field in the board frame, uT."""
    heading, dip = np.deg2rad(config.north_heading_deg), np.deg2rad(config.inclination_deg)
    north = np.array([np.sin(heading), np.cos(heading), 0.0])
    return config.intensity_uT * (np.cos(dip) * north - np.sin(dip) * np.array([0.0, 0.0, 1.0]))


@dataclass(frozen=True)
class IdealSignals:
    """Noise-free sensor outputs, (E, K, 3) each, sensor frame."""

    gyro: np.ndarray  # rad/s
    accel: np.ndarray  # m/s^2
    mag: np.ndarray  # uT


def ideal_signals(
    rotation: np.ndarray,
    position: np.ndarray,
    step_s: float,
    gravity: np.ndarray,
    field: np.ndarray,
) -> IdealSignals:
    """Ideal outputs from sensor poses at t - h, t, t + h.

    ``rotation`` (3, E, K, 3, 3) sensor to board and ``position`` (3, E, K, 3) m, stacked over
    the three times; ``step_s`` is h. Central differences of a closed-form motion.
    """
    before, now, after = rotation
    omega = rotation_vector(np.swapaxes(before, -1, -2) @ after) / (2.0 * step_s)
    acceleration = (position[2] - 2.0 * position[1] + position[0]) / step_s**2
    to_sensor = np.swapaxes(now, -1, -2)
    specific_force = np.einsum("ekij,ekj->eki", to_sensor, acceleration - gravity)
    mag = np.einsum("ekij,j->eki", to_sensor, field)
    return IdealSignals(gyro=omega, accel=specific_force, mag=mag)


@dataclass(frozen=True)
class DeviceErrors:
    """One IMU's fixed (factory) errors. The simulator's ground truth for calibration tests."""

    gyro_offset_rad_s: np.ndarray  # (3,)
    accel_offset_m_s2: np.ndarray  # (3,)
    accel_scale: np.ndarray  # (3,) multiplicative, 1 = exact
    hard_iron_uT: np.ndarray  # (3,)
    soft_iron: np.ndarray  # (3, 3) symmetric

    def to_dict(self) -> dict[str, list]:
        return {name: np.asarray(value).tolist() for name, value in self.__dict__.items()}


def sample_device(config: ImuConfig, rng: np.random.Generator) -> DeviceErrors:
    perturbation = rng.normal(0.0, config.soft_iron_std, (3, 3))
    return DeviceErrors(
        gyro_offset_rad_s=np.deg2rad(rng.normal(0.0, config.gyro_offset_std_dps, 3)),
        accel_offset_m_s2=rng.normal(0.0, config.accel_offset_std_mg, 3) * 1e-3 * 9.80665,
        accel_scale=1.0 + rng.normal(0.0, config.accel_scale_std, 3),
        hard_iron_uT=rng.normal(0.0, config.hard_iron_std_uT, 3),
        soft_iron=np.eye(3) + 0.5 * (perturbation + perturbation.T),
    )


def _quantise(values: np.ndarray, lsb: float, full_scale: float, bits: int) -> np.ndarray:
    """Saturate at the range, then round to the ADC's least significant bit."""
    limit = 2 ** (bits - 1)
    counts = np.clip(np.round(np.clip(values, -full_scale, full_scale) / lsb), -limit, limit - 1)
    return counts * lsb


def measure(
    ideal: IdealSignals,
    device: DeviceErrors,
    session: np.ndarray,
    config: ImuConfig,
    sample_rate_hz: float,
    rng: np.random.Generator,
) -> IdealSignals:
    """Sensor outputs as the part reports them, (E, K, 3) each, sensor frame, SI units."""
    if not config.enabled:
        return ideal
    n, k, _ = ideal.gyro.shape
    sessions, inverse = np.unique(session, return_inverse=True)
    turn_on_gyro = np.deg2rad(rng.normal(0.0, config.gyro_turn_on_std_dps, (len(sessions), 3)))[inverse]
    turn_on_accel = rng.normal(0.0, config.accel_turn_on_std_mg, (len(sessions), 3))[inverse] * 1e-3 * 9.80665
    white = np.sqrt(sample_rate_hz / 2.0)
    walk_step = np.deg2rad(config.gyro_bias_walk_dps_rts) / np.sqrt(sample_rate_hz)
    walk = np.cumsum(rng.normal(0.0, walk_step, (n, k, 3)), axis=1)
    gyro = (
        ideal.gyro
        + device.gyro_offset_rad_s
        + turn_on_gyro[:, None, :]
        + walk
        + rng.normal(0.0, np.deg2rad(config.gyro_noise_density_dps_rthz) * white, (n, k, 3))
    )
    accel = (
        ideal.accel * device.accel_scale
        + device.accel_offset_m_s2
        + turn_on_accel[:, None, :]
        + rng.normal(0.0, config.accel_noise_density_ug_rthz * 1e-6 * 9.80665 * white, (n, k, 3))
    )
    mag = (
        np.einsum("ij,ekj->eki", device.soft_iron, ideal.mag)
        + device.hard_iron_uT
        + rng.normal(0.0, config.mag_noise_std_uT, (n, k, 3))
    )
    bits = config.adc_bits
    gyro_range = np.deg2rad(config.gyro_range_dps)
    accel_range = config.accel_range_g * 9.80665
    return IdealSignals(
        gyro=_quantise(gyro, gyro_range / 2 ** (bits - 1), gyro_range, bits),
        accel=_quantise(accel, accel_range / 2 ** (bits - 1), accel_range, bits),
        mag=_quantise(mag, config.mag_lsb_uT, config.mag_range_uT, bits),
    )
