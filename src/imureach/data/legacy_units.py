"""Units of the original device's raw values (its serial stream and its recordings): they were
never documented, so they are a setting, converted here to the dataset's units."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from imureach.errors import InputError

STANDARD_GRAVITY_M_S2 = 9.80665
# factor from each accepted raw unit to the dataset's unit (rad/s, m/s^2, uT)
GYRO_TO_RAD_S = {"deg/s": math.pi / 180.0, "rad/s": 1.0}
ACCEL_TO_M_S2 = {"g": STANDARD_GRAVITY_M_S2, "m/s^2": 1.0}
MAG_TO_UT = {"mG": 0.1, "uT": 1.0, "gauss": 100.0}


def _check_unit(field: str, unit: str, choices: dict[str, float]) -> None:
    if unit not in choices:
        expected = ", ".join(repr(c) for c in choices)
        raise InputError(f"LegacyUnits.{field}: unknown unit {unit!r} (expected one of {expected})")


@dataclass(frozen=True)
class LegacyUnits:
    """Units of the raw values on the wire; the original authors never documented them.

    The defaults are those of the common SparkFun / Kris Winer MPU-9250 Arduino library.
    """

    gyro: str = "deg/s"
    accel: str = "g"
    mag: str = "mG"

    def __post_init__(self) -> None:
        _check_unit("gyro", self.gyro, GYRO_TO_RAD_S)
        _check_unit("accel", self.accel, ACCEL_TO_M_S2)
        _check_unit("mag", self.mag, MAG_TO_UT)

    def to_si(self) -> np.ndarray:
        """(18,) float64: multiply raw values by this to get rad/s, m/s^2, uT (IMU_CHANNELS order)."""
        band = [GYRO_TO_RAD_S[self.gyro]] * 3 + [ACCEL_TO_M_S2[self.accel]] * 3 + [MAG_TO_UT[self.mag]] * 3
        return np.array(band * 2, dtype=np.float64)
