"""Motion onset from the wrist gyroscope: where a reach starts, and when the arm is still again.

The gyroscope's offset is learnt while the arm rests (it differs between power-ups), so the
threshold applies to the rotation rate itself: robust to offsets of several deg/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.data.schema import IMU_CHANNELS

WRIST_GYRO = [IMU_CHANNELS.index(f"wrist_gyro_{axis}") for axis in "xyz"]


@dataclass(frozen=True)
class OnsetConfig:
    threshold_rad_s: float = 0.5  # reaches turn the wrist by several rad/s; tremor and sway by < 0.1
    confirm_samples: int = 3  # samples above the threshold before a motion counts
    rest_s: float = 0.4  # still this long: the reach is over and the detector re-arms
    offset_time_constant_s: float = 2.0  # how fast the resting offset estimate follows drift

    def __post_init__(self) -> None:
        if self.threshold_rad_s <= 0 or self.confirm_samples < 1 or self.rest_s <= 0:
            raise ValueError("onset: threshold_rad_s and rest_s must be positive and confirm_samples at least 1")


class OnsetDetector:
    """Per sample: ``update`` returns how many samples ago the motion started, on the sample
    that confirms an onset, else None. ``moving`` is True from onset until the arm rests again."""

    def __init__(self, config: OnsetConfig, sample_rate_hz: float) -> None:
        self.config = config
        self._rest_samples = max(1, round(config.rest_s * sample_rate_hz))
        self._alpha = 1.0 / max(1.0, config.offset_time_constant_s * sample_rate_hz)
        self.reset()

    def reset(self) -> None:
        self._offset_rad_s: np.ndarray | None = None
        self._above = 0
        self._still = 0
        self.moving = False

    def update(self, values: np.ndarray) -> int | None:
        gyro = values[WRIST_GYRO].astype(np.float64)
        if self._offset_rad_s is None:
            self._offset_rad_s = gyro.copy()
        fast = float(np.linalg.norm(gyro - self._offset_rad_s)) > self.config.threshold_rad_s
        if self.moving:
            self._still = 0 if fast else self._still + 1
            if self._still >= self._rest_samples:
                self.moving, self._above = False, 0
            return None
        if not fast:
            self._offset_rad_s += self._alpha * (gyro - self._offset_rad_s)
            self._above = 0
            return None
        self._above += 1
        if self._above < self.config.confirm_samples:
            return None
        self.moving, self._still = True, 0
        return self._above - 1
