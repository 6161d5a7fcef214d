"""The bands' own sensor errors, fitted from readings at rest: no truth, no special motion.

An MPU-9250 class band reads gravity with an offset and a scale error per axis, the Earth's field
through hard and soft iron, and rotation with an offset. They are fixed per device (a band keeps
them from session to session), so they are fitted once from any set of its readings where the arm
is still: the specific force there is gravity alone (its norm is g), and the field is the Earth's
(one norm, and one angle to gravity: the dip), whatever the band's pose. The field's norm is kept
as the readings give it (uT), since the models read the corrected vectors as they read raw ones.

The fit needs poses that turn the band several ways; a band that hangs one way only leaves the
offset along its long axis loosely determined, which a joint-axis estimate tolerates (it reads
directions, docs/models.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.data.schema import BANDS, IMU_CHANNELS
from imureach.errors import InputError

GRAVITY_M_S2 = 9.80665
QUIET_RAD_S = np.deg2rad(10.0)  # both bands turning slower than this: the arm is at rest
MIN_QUIET_SAMPLES = 200  # fewer quiet samples than this cannot pin 9 + 12 parameters per band
FIT_SAMPLES = 4000  # at most this many quiet samples per fit (spread evenly): enough, and quick


@dataclass(frozen=True)
class BandCalibration:
    """One band's fitted errors; ``correct`` applies their inverse."""

    gyro_offset_rad_s: np.ndarray  # (3,)
    accel_offset_m_s2: np.ndarray  # (3,)
    accel_scale: np.ndarray  # (3,) reading per true m/s^2
    mag_centre_uT: np.ndarray  # (3,) hard iron
    mag_matrix: np.ndarray  # (3, 3) symmetric: corrected field = matrix @ (reading - centre)

    def correct(self, gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(..., 3) raw readings (rad/s, m/s^2, uT) -> the same with the band's errors taken out."""
        return (gyro - self.gyro_offset_rad_s, (accel - self.accel_offset_m_s2) / self.accel_scale,
                (mag - self.mag_centre_uT) @ self.mag_matrix.T)

    def to_vector(self) -> np.ndarray:
        """(21,) float64: offsets, scale, centre, matrix (row-major), for a checkpoint's buffer."""
        return np.concatenate([self.gyro_offset_rad_s, self.accel_offset_m_s2, self.accel_scale,
                               self.mag_centre_uT, self.mag_matrix.reshape(9)])

    @classmethod
    def from_vector(cls, values: np.ndarray) -> "BandCalibration":
        values = np.asarray(values, dtype=np.float64)
        if values.shape != (21,):
            raise InputError(f"a band's calibration is 21 numbers, got shape {values.shape}")
        scale, iron = values[6:9], values[12:21].reshape(3, 3)
        if not np.isfinite(values).all() or not (scale > 0).all() or not abs(np.linalg.det(iron)) > 1e-9:
            raise InputError("a band's calibration is damaged (numbers not finite, an accelerometer scale <= 0 or a "
                             "singular magnetometer matrix): the checkpoint's device_calibration was not written by "
                             "imureach's training; retrain the model")
        return cls(values[0:3], values[3:6], values[6:9], values[9:12], values[12:21].reshape(3, 3))

    @classmethod
    def identity(cls) -> "BandCalibration":
        zeros = np.zeros(3)
        return cls(zeros, zeros, np.ones(3), zeros, np.eye(3))


@dataclass(frozen=True)
class DeviceCalibration:
    """Both arm bands' fitted errors (imureach.data.schema.BANDS order)."""

    bands: dict[str, BandCalibration]

    def correct(self, imu: np.ndarray) -> np.ndarray:
        """(..., 18) IMU_CHANNELS raw -> corrected, same layout and units (float64)."""
        out = np.array(imu, dtype=np.float64)
        for band in BANDS:
            start = IMU_CHANNELS.index(f"{band}_gyro_x")
            gyro, accel, mag = (out[..., start + 3 * k:start + 3 * k + 3] for k in range(3))
            corrected = self.bands[band].correct(gyro, accel, mag)
            out[..., start:start + 9] = np.concatenate(corrected, axis=-1)
        return out

    def to_vector(self) -> np.ndarray:
        """(42,) float64, BANDS order."""
        return np.concatenate([self.bands[band].to_vector() for band in BANDS])

    @classmethod
    def from_vector(cls, values: np.ndarray) -> "DeviceCalibration":
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.shape != (21 * len(BANDS),):
            raise InputError(f"a device calibration is {21 * len(BANDS)} numbers, got {values.size}")
        return cls({band: BandCalibration.from_vector(values[21 * i:21 * (i + 1)]) for i, band in enumerate(BANDS)})


def quiet_mask(imu: np.ndarray) -> np.ndarray:
    """(...,) bool: samples where both bands turn slower than QUIET_RAD_S (the arm at rest)."""
    quiet = np.ones(imu.shape[:-1], dtype=bool)
    for band in BANDS:
        start = IMU_CHANNELS.index(f"{band}_gyro_x")
        quiet &= np.linalg.norm(imu[..., start:start + 3], axis=-1) < QUIET_RAD_S
    return quiet


_GYRO_INDEX = [IMU_CHANNELS.index(f"{band}_gyro_{axis}") for band in BANDS for axis in "xyz"]


def quiet_sample(values: np.ndarray) -> bool:
    """One sample's (18,) IMU values at rest, as ``quiet_mask`` judges it: from plain floats, for
    the 60 Hz path (about 3 us against 16 with ``quiet_mask`` on one sample)."""
    gyro = [float(values[i]) for i in _GYRO_INDEX]
    limit = QUIET_RAD_S**2
    return all(sum(v * v for v in gyro[3 * b:3 * b + 3]) < limit for b in range(len(BANDS)))


def fit_device(imu: np.ndarray) -> DeviceCalibration:
    """Fit both bands' errors from (..., 18) raw IMU_CHANNELS readings (any number of episodes)."""
    samples = np.asarray(imu, dtype=np.float64).reshape(-1, len(IMU_CHANNELS))
    samples = samples[np.all(np.isfinite(samples), axis=1)]
    quiet = samples[quiet_mask(samples)]
    if len(quiet) < MIN_QUIET_SAMPLES:
        raise InputError(f"the device's calibration needs at least {MIN_QUIET_SAMPLES} samples at rest (both "
                         f"bands turning slower than {np.rad2deg(QUIET_RAD_S):.0f} deg/s), got {len(quiet)}: "
                         "record more reaches (each begins and ends at rest)")
    quiet = quiet[np.linspace(0, len(quiet) - 1, min(len(quiet), FIT_SAMPLES)).astype(int)]
    return DeviceCalibration({band: _fit_band(quiet, band) for band in BANDS})


def _fit_band(quiet: np.ndarray, band: str) -> BandCalibration:
    start = IMU_CHANNELS.index(f"{band}_gyro_x")
    gyro, accel, mag = (quiet[:, start + 3 * k:start + 3 * k + 3] for k in range(3))
    offset, scale = _fit_accel(accel)
    up = (accel - offset) / scale
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    centre, matrix = _fit_mag(mag, up)
    return BandCalibration(np.median(gyro, axis=0), offset, scale, centre, matrix)


def _fit_accel(accel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offset (3,) and scale (3,) that put every reading at rest on the sphere of radius g."""
    from scipy.optimize import least_squares

    def residual(p: np.ndarray) -> np.ndarray:
        return np.linalg.norm((accel - p[:3]) / p[3:], axis=1) - GRAVITY_M_S2

    # soft L1: a sample taken for rest while the arm accelerated gently must not pull the sphere
    fit = least_squares(residual, np.r_[np.zeros(3), np.ones(3)], loss="soft_l1", f_scale=0.05)
    return fit.x[:3], fit.x[3:]


def _symmetric(p: np.ndarray) -> np.ndarray:
    return np.array([[p[0], p[3], p[4]], [p[3], p[1], p[5]], [p[4], p[5], p[2]]])


def _fit_mag(mag: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre (3,) and symmetric matrix (3, 3) that give one field norm and one dip at every pose.

    Unknowns: the centre, the matrix (6) and the sine of the dip; the norm is fixed at 1 in the fit
    (a sphere alone leaves a band turned few ways poorly determined; the dip ties each reading to
    gravity, which the accelerometer gives), then the matrix is scaled back to the readings' uT.
    """
    from scipy.optimize import least_squares

    centre0 = mag.mean(axis=0)
    norm0 = float(np.median(np.linalg.norm(mag - centre0, axis=1)))

    def residual(p: np.ndarray) -> np.ndarray:
        field = (mag - p[:3]) @ _symmetric(p[3:9]).T
        return np.r_[np.linalg.norm(field, axis=1) - 1.0, np.sum(field * up, axis=1) + p[9]]

    start = np.r_[centre0, np.full(3, 1.0 / norm0), np.zeros(3), 0.5]
    fit = least_squares(residual, start, loss="soft_l1", f_scale=0.02)
    centre, matrix = fit.x[:3], _symmetric(fit.x[3:9])
    intensity = float(np.median(np.linalg.norm(mag - centre, axis=1)))
    return centre, matrix * intensity
