"""Motion onset from the wrist gyroscope: where a reach starts, and when the arm is still again.

The gyroscope's offset is learnt while the arm rests (it differs between power-ups), so the
threshold applies to the rotation rate itself: robust to offsets of several deg/s.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from imureach.data.schema import IMU_CHANNELS
from imureach.errors import InputError

WRIST_GYRO = [IMU_CHANNELS.index(f"wrist_gyro_{axis}") for axis in "xyz"]


@dataclass(frozen=True)
class OnsetConfig:
    threshold_rad_s: float = 0.5  # reaches turn the wrist by several rad/s; tremor and sway by < 0.1
    confirm_samples: int = 3  # samples above the threshold before a motion counts
    still_window_s: float = 0.17  # the arm is still when the rate varies this little over this long
    still_spread_rad_s: float = 0.2
    rest_s: float = 0.4  # still this long: the reach is over and the detector re-arms

    def __post_init__(self) -> None:
        if self.threshold_rad_s <= 0 or self.confirm_samples < 1 or self.rest_s <= 0 or self.still_window_s <= 0:
            raise InputError("onset: threshold_rad_s, still_window_s and rest_s must be positive and "
                             "confirm_samples at least 1")


class OnsetDetector:
    """Per sample: ``update`` returns how many samples ago the motion started, on the sample
    that confirms an onset, else None. ``moving`` is True from onset until the arm rests again.

    Stillness is judged from how little the rate varies, not from its value, so the resting offset
    is learnt only from still stretches: a stream joined in the middle of a motion waits for the
    next rest before it can see an onset, instead of taking a moving sample for the offset.
    """

    def __init__(self, config: OnsetConfig, sample_rate_hz: float) -> None:
        self.config = config
        self._rest_samples = max(1, round(config.rest_s * sample_rate_hz))
        self._window = max(2, round(config.still_window_s * sample_rate_hz))
        self.reset()

    def reset(self) -> None:
        self._offset_rad_s: np.ndarray | None = None
        self._recent: deque[np.ndarray] = deque(maxlen=self._window)
        self._above = 0
        self._still = 0
        self.moving = False

    def _still_now(self) -> bool:
        if len(self._recent) < self._window:
            return False
        recent = np.array(self._recent)
        return float(np.ptp(recent, axis=0).max()) < self.config.still_spread_rad_s

    def update(self, values: np.ndarray) -> int | None:
        gyro = values[WRIST_GYRO].astype(np.float64)
        self._recent.append(gyro)
        still = self._still_now()
        if self.moving:
            self._still = self._still + 1 if still else 0
            if self._still >= self._rest_samples:
                self.moving, self._above = False, 0
                self._offset_rad_s = np.mean(self._recent, axis=0)
            return None
        if still:
            self._offset_rad_s = np.mean(self._recent, axis=0)
        if self._offset_rad_s is None:
            return None  # no rest seen yet: nothing to measure a motion against
        if float(np.linalg.norm(gyro - self._offset_rad_s)) <= self.config.threshold_rad_s:
            self._above = 0
            return None
        self._above += 1
        if self._above < self.config.confirm_samples:
            return None
        self.moving, self._still = True, 0
        return self._above - 1


@dataclass(frozen=True)
class StopConfig:
    # both bands at rest (imureach.features.device.quiet_sample) this long after the hand has moved:
    # the reach's motion is over (3 samples at 60 Hz, the rest the board's lean counts from too)
    still_s: float = 0.05

    def __post_init__(self) -> None:
        if not (isinstance(self.still_s, (int, float)) and self.still_s > 0):
            raise InputError(f"stop: still_s must be a positive number of seconds, got {self.still_s!r}")


class StopDetector:
    """The reach's end as the stream sees it: ``stopped`` from the first rest of both bands
    (``still_s`` of samples in a row, at least one) after the hand has moved since the reach began
    (``reset``) until the hand moves again; then not again in this reach: the way back to rest, or a
    hold that a tremor breaks, is not the reach's end."""

    def __init__(self, config: StopConfig, sample_rate_hz: float) -> None:
        self.config = config
        self.still_samples = max(1, round(config.still_s * sample_rate_hz))
        self.reset()

    def reset(self) -> None:
        """A new reach: its rest first."""
        self.moved = False  # the hand has moved since the reach began
        self.stopped = False
        self._still = 0
        self._ended = False  # stopped, then moved again: this reach's end is past

    def update(self, quiet: bool) -> bool:
        """One sample, whether both bands were at rest; returns ``stopped``."""
        if self._ended:
            return False
        if not quiet:
            self._ended, self.stopped = self.stopped, False
            self.moved, self._still = True, 0
            return False
        self._still += 1
        self.stopped = self.moved and self._still >= self.still_samples
        return self.stopped
