"""The paper's feature subsets (Tables 1 and 2), looked up by name."""

from __future__ import annotations

import numpy as np

from imureach.data.schema import BANDS, IMU_CHANNELS
from imureach.errors import InputError


def _channels(bands: tuple[str, ...], sensors: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(c for c in IMU_CHANNELS if c.rsplit("_", 2)[0] in bands and c.rsplit("_", 2)[1] in sensors)


FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "all": IMU_CHANNELS,
    "accel": _channels(BANDS, ("accel",)),
    "accel_mag": _channels(BANDS, ("accel", "mag")),
    "gyro": _channels(BANDS, ("gyro",)),
    "mag": _channels(BANDS, ("mag",)),
    "wrist_only": _channels(("wrist",), ("gyro", "accel", "mag")),
    "upper_arm_only": _channels(("upper_arm",), ("gyro", "accel", "mag")),
}

# Paper names of the feature sets, for tables.
FEATURE_SET_LABELS: dict[str, str] = {
    "all": "All sensors",
    "accel": "Accelerometers",
    "accel_mag": "Accel. & Magn.",
    "gyro": "Gyroscopes",
    "mag": "Magnetometers",
    "wrist_only": "Wrist only",
    "upper_arm_only": "Upper-arm only",
}


def feature_channels(name: str) -> tuple[str, ...]:
    if name not in FEATURE_SETS:
        raise InputError(f"unknown feature set {name!r}; choose from {sorted(FEATURE_SETS)}")
    return FEATURE_SETS[name]


def select_channels(imu: np.ndarray, name: str) -> np.ndarray:
    """(..., C) columns of the feature set from (..., 18) IMU values in IMU_CHANNELS order."""
    index = [IMU_CHANNELS.index(c) for c in feature_channels(name)]
    return imu[..., index]
