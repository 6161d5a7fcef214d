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
        spread = 0.0
        for axis in zip(*self._recent):
            if not math.isfinite(sum(axis)):
                return False  # a reading that is no number: not still
            spread = max(spread, max(axis) - min(axis))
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
    # a later rest of the same reach this much nearer the board than the last stop (m, along its
    # normal): the hand paused on its way and went on, and the reach ends there (None: the first
    # rest ends the reach). The way back to rest goes away from the board, a hold that a tremor
    # breaks rests where it was, and the hand cannot go far past the board's plane.
    onward_m: float | None = 0.05
    # a reach whose first rest is this much farther from the board (m, along its normal) than where it
    # began went back, to a rest pose by the body: none of its rests is a reach's end. A reach to the
    # board ends nearer it: on the study's reaches from 2 cm (a rest pose may hold the wrist 8 cm
    # from the board), and from -4 cm for a wrist estimated without the trunk's lean, which carries
    # the hand forward; a way back by the body goes tens of centimetres away
    away_m: float | None = 0.10
    # a reach that begins this near (m) where the reach before it stopped is the way back from it too
    # (a hold at the board of about half a second re-arms the onset detector), unless its first rest
    # is onward_m nearer the board than its start (the hand paused on its way that long): a way back
    # to a rest pose near the board. At its onset the hand has moved a few samples, a few centimetres
    return_m: float | None = 0.10

    def __post_init__(self) -> None:
        if not (isinstance(self.still_s, (int, float)) and self.still_s > 0):
            raise InputError(f"stop: still_s must be a positive number of seconds, got {self.still_s!r}")
        for name in ("onward_m", "away_m", "return_m"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float)) and value > 0):
                raise InputError(f"stop: {name} must be a positive distance in metres or None, got {value!r}")


class StopDetector:
    """The reach's end as the stream sees it: ``stopped`` from the first rest of both bands
    (``still_s`` of samples in a row, at least one) after the hand has moved since the reach began
    (``reset``), until the hand moves again; ``stops`` counts them in the reach. Each rest is judged
    once, on its first ``still_s``: the first ends the reach unless it lies ``away_m`` farther from
    the board than where the reach began (the way back), or, in a reach reset as ``returning`` (it
    began where the last one stopped), unless it lies ``onward_m`` nearer the board than that; a
    later rest ends it again only ``onward_m`` nearer the board than the last stop (a pause on the
    way, then the reach's end).

    ``toward_board_m`` is the sample's wrist estimate along the board's normal (the board frame's y,
    m: larger is nearer the board), before anything that moves it while the hand rests (the board's
    lean); None where there is none: then the first rest ends a reach (none a returning one), and
    no later rest does."""

    def __init__(self, config: StopConfig, sample_rate_hz: float) -> None:
        self.config = config
        self.still_samples = max(1, round(config.still_s * sample_rate_hz))
        self.reset()

    def reset(self, returning: bool = False) -> None:
        """A new reach: its rest first; ``returning``: the way back from the last one's end."""
        self.moved = False  # the hand has moved since the reach began
        self.stopped = False
        self.stops = 0
        self.returning = returning
        self._start: _Mean | None = None  # the wrist along the normal at the reach's first sample
        self._still = 0
        self._last_stop: float | None = None  # the wrist along the normal at the last stop's rest
        self._rest = _Mean()  # the current rest's first still_samples

    def update(self, quiet: bool, toward_board_m: float | None = None) -> bool:
        """One sample, whether both bands were at rest; returns ``stopped``."""
        if self._start is None:
            self._start = _Mean()
            self._start.add(toward_board_m)
        if not quiet:
            self.stopped, self.moved, self._still = False, True, 0
            self._rest = _Mean()
            return False
        self._still += 1
        if self._still <= self.still_samples:
            self._rest.add(toward_board_m)
        if self.moved and self._still == self.still_samples and self._ends_here():
            self.stopped, self.stops = True, self.stops + 1
            self._last_stop = self._rest.value
        return self.stopped

    def _ends_here(self) -> bool:
        """Whether this rest, its first still_samples seen, is where the reach ends (for now)."""
        onward, here = self.config.onward_m, self._rest.value
        if self.stops:
            return onward is not None and self._last_stop is not None and here is not None \
                and here - self._last_stop >= onward
        start = self._start.value
        if here is None or start is None:
            return not self.returning
        travel = here - start
        if self.config.away_m is not None and travel <= -self.config.away_m:
            return False  # the way back
        return not self.returning or (onward is not None and travel >= onward)


class _Mean:
    """A running mean of finite numbers; None while it has none, or once any was missing."""

    def __init__(self) -> None:
        self.total, self.count, self.missing = 0.0, 0, False

    def add(self, value: float | None) -> None:
        if value is None or not math.isfinite(value):
            self.missing = True
            return
        self.total, self.count = self.total + float(value), self.count + 1

    @property
    def value(self) -> float | None:
        return None if self.missing or self.count == 0 else self.total / self.count
