"""Motion onset from the wrist gyroscope: where a reach starts, and when the arm is still again.

The gyroscope's offset is learnt while the arm rests (it differs between power-ups), so the
threshold applies to the rotation rate itself: robust to offsets of several deg/s.
"""

from __future__ import annotations

import math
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
        # plain floats, rad/s: one sample's work on the 60 Hz path is a few microseconds
        self._offset_rad_s: tuple[float, ...] | None = None
        self._recent: deque[tuple[float, ...]] = deque(maxlen=self._window)
        self._above = 0
        self._still = 0
        self.moving = False

    def _still_now(self) -> bool:
        if len(self._recent) < self._window:
            return False
        spread = max(max(axis) - min(axis) for axis in zip(*self._recent))
        return spread < self.config.still_spread_rad_s

    def _recent_mean(self) -> tuple[float, ...]:
        return tuple(math.fsum(axis) / len(self._recent) for axis in zip(*self._recent))

    def update(self, values: np.ndarray) -> int | None:
        gyro = tuple(float(values[i]) for i in WRIST_GYRO)
        self._recent.append(gyro)
        still = self._still_now()
        if self.moving:
            self._still = self._still + 1 if still else 0
            if self._still >= self._rest_samples:
                self.moving, self._above = False, 0
                self._offset_rad_s = self._recent_mean()
            return None
        if still:
            self._offset_rad_s = self._recent_mean()
        if self._offset_rad_s is None:
            return None  # no rest seen yet: nothing to measure a motion against
        if math.dist(gyro, self._offset_rad_s) <= self.config.threshold_rad_s:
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
    # a later rest of the same reach this much nearer the board than the stop (m, along the board's
    # normal): the hand only paused on its way, and the reach ends there instead (None: the first
    # rest ends it). The way back to rest goes away from the board; a hold that a tremor breaks
    # rests where it was; and the hand cannot go far past the board's plane: none of them is "nearer".
    onward_m: float | None = 0.05

    def __post_init__(self) -> None:
        if not (isinstance(self.still_s, (int, float)) and self.still_s > 0):
            raise InputError(f"stop: still_s must be a positive number of seconds, got {self.still_s!r}")
        if self.onward_m is not None and not (isinstance(self.onward_m, (int, float)) and self.onward_m > 0):
            raise InputError(f"stop: onward_m must be a positive distance in metres or None, got {self.onward_m!r}")


class StopDetector:
    """The reach's end as the stream sees it: ``stopped`` from the first rest of both bands
    (``still_s`` of samples in a row, at least one) after the hand has moved since the reach began
    (``reset``) until the hand moves again. Then only a rest at least ``onward_m`` nearer the board
    than the last stop (a pause on the way, then the reach's true end) stops it again: the way back
    to rest, or a hold that a tremor breaks, is not the reach's end.

    ``toward_board_m`` is the sample's wrist estimate along the board's normal (the board frame's y,
    m: larger is nearer the board), None where there is none (then no rest can go on from a stop)."""

    def __init__(self, config: StopConfig, sample_rate_hz: float) -> None:
        self.config = config
        self.still_samples = max(1, round(config.still_s * sample_rate_hz))
        self.reset()

    def reset(self) -> None:
        """A new reach: its rest first."""
        self.moved = False  # the hand has moved since the reach began
        self.stopped = False
        self.stops = 0  # this reach's stops: a second one is a pause's end's
        self._still = 0
        self._ended = False  # stopped, then moved again: a stop is past
        self._stop_toward = _Mean()  # the last stop's wrist along the board's normal
        self._rest_toward = _Mean()  # the current rest's, since its first sample

    def update(self, quiet: bool, toward_board_m: float | None = None) -> bool:
        """One sample, whether both bands were at rest; returns ``stopped``."""
        if not quiet:
            self._ended = self._ended or self.stopped
            self.stopped, self.moved, self._still = False, True, 0
            self._rest_toward = _Mean()
            return False
        self._still += 1
        self._rest_toward.add(toward_board_m)
        if not self.stopped and self.moved and self._still >= self.still_samples and self._may_stop():
            self.stopped, self.stops = True, self.stops + 1
            self._stop_toward = _Mean()
            self._stop_toward.take(self._rest_toward)
        elif self.stopped:
            self._stop_toward.add(toward_board_m)
        return self.stopped

    def _may_stop(self) -> bool:
        """The first rest after the motion; after a stop, a rest nearer the board by ``onward_m``."""
        if not self._ended:
            return True
        onward, before, now = self.config.onward_m, self._stop_toward.value, self._rest_toward.value
        return onward is not None and before is not None and now is not None and now - before >= onward


class _Mean:
    """A running mean of finite numbers; None while it has none (or any was missing)."""

    def __init__(self) -> None:
        self.total, self.count, self.missing = 0.0, 0, False

    def add(self, value: float | None) -> None:
        if value is None or not np.isfinite(value):
            self.missing = True
            return
        self.total, self.count = self.total + float(value), self.count + 1

    def take(self, other: "_Mean") -> None:
        """Become a copy of ``other``."""
        self.total, self.count, self.missing = other.total, other.count, other.missing

    @property
    def value(self) -> float | None:
        return None if self.missing or self.count == 0 else self.total / self.count
