"""Plausibility of one decoded sample: finite, and inside what an MPU-9250-class IMU can report."""

from __future__ import annotations

import numpy as np

from imureach.data.schema import IMU_CHANNELS

# full scales (2000 deg/s, 16 g, 4912 uT) with a 5 % margin: beyond them a value is corruption
_LIMITS = {"gyro": 34.9 * 1.05, "accel": 156.9 * 1.05, "mag": 4912.0 * 1.05}
LIMITS = np.array([_LIMITS[name.rsplit("_", 2)[1]] for name in IMU_CHANNELS], dtype=np.float32)


def sample_problem(values: np.ndarray, used: np.ndarray) -> str | None:
    """None for a usable sample, else "nan" or "out_of_range" (the counter it is counted under)."""
    wanted = values[used]
    if not np.isfinite(wanted).all():
        return "nan"
    if (np.abs(wanted) > LIMITS[used]).any():
        return "out_of_range"
    return None
