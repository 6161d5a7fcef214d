"""The trunk's lean at the reach's end, from the board: where the arm bands alone cannot see it.

A person who reaches beyond a comfortable arm's length leans the trunk towards the target, and the
trunk's shift carries the shoulder along the line of the reach (trunk and arm move together in
reaches that recruit the trunk: Kaminski, Bock & Gentile, Exp. Brain Res. 106, 1995; little for
targets within reach: Cirstea & Levin, Brain 123, 2000; docs/simulator.md). A given shoulder (a
profile, hand-overs, a known place) is where the shoulder was at the reach's start, so the
shoulder plus the arm vector falls short of the hand by that shift. Once the hand has stopped at
the board, the hand is in the plane ``hand_depth_m`` in front of its surface, and the shoulder
moved along the arm's own line: the wrist is where that line, from the given shoulder, meets the
plane. Used only where nothing else measures the lean (no torso band's estimate), only with the
arm extended, and only once the hand has moved and stopped: during the reach the board says
nothing of how far the trunk has gone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.data.board import Board
from imureach.errors import InputError
from imureach.features.device import quiet_sample


@dataclass(frozen=True)
class BoardLeanConfig:
    # the wrist in front of the touched board surface (the calibration's touch depth, calibration.fit)
    hand_depth_m: float = 0.045
    # the trunk's shift at most: the largest at a reach's end is 0.23 m (p2's lowest cells; 95th
    # percentile 0.16 m, median 34 mm; 200 study reaches each of p1-p3); a line that meets the
    # plane farther beyond the arm's tip is not a reach's end there
    max_lean_m: float = 0.25
    # the arm vector's estimate may overshoot the plane by its error (17 mm median on test): a wrist
    # up to this far beyond the plane is brought back onto it
    max_overshoot_m: float = 0.05
    # the arm's direction into the board at least (the unit vector's y; 0.37 at the least at a
    # reach's end): an arm hanging at rest, or held sideways, does not point at the board
    min_into_board: float = 0.2
    # the line meets the plane within the board's edges widened by this
    margin_m: float = 0.10
    # the arm vector at least this share of the arm's length (upper arm + forearm): a reach that
    # leans ends with the arm at 0.88 to 0.91 of it (the comfortable 0.92 less the trunk's own
    # 1 to 4 cm, docs/simulator.md); the rest poses in front of the body (belly, chest) hold it at
    # 0.80 and 0.45 (their centres), and a person standing close to the board may point them at it
    min_extension: float = 0.82
    # consecutive samples at rest (both bands, imureach.features.device.quiet_mask) after the hand
    # has moved before the lean begins to count, and over which it then ramps in: 0.05 s and
    # 0.1 s at 60 Hz
    still_samples: int = 3
    ramp_samples: int = 6

    def __post_init__(self) -> None:
        if not (self.hand_depth_m >= 0 and self.max_lean_m > 0 and self.max_overshoot_m >= 0
                and 0 < self.min_into_board <= 1 and self.margin_m >= 0 and 0 <= self.min_extension < 1):
            raise InputError("board lean: need hand_depth_m >= 0, max_lean_m > 0, max_overshoot_m >= 0, "
                             "0 < min_into_board <= 1, margin_m >= 0 and 0 <= min_extension < 1")
        if self.still_samples < 0 or self.ramp_samples < 1:
            raise InputError("board lean: need still_samples >= 0 and ramp_samples >= 1")


def board_point(shoulder_m: np.ndarray, wrist_m: np.ndarray, board: Board = Board(),
                config: BoardLeanConfig = BoardLeanConfig(), arm_length_m: float | None = None
                ) -> np.ndarray | None:
    """(3,) m, board frame: where the line from ``shoulder_m`` through ``wrist_m`` meets the hand's
    plane in front of the board, or None where it is no reach's end there (the arm bent, short of
    ``config.min_extension`` of ``arm_length_m``, m, where given; not pointing into the board; the
    plane beyond the largest lean or behind the wrist by more than its error; the point off the
    board)."""
    shoulder, wrist = np.asarray(shoulder_m, np.float64), np.asarray(wrist_m, np.float64)
    line = _reach_line(wrist - shoulder, config, arm_length_m)
    if line is None:
        return None
    length, direction = line
    along = (-config.hand_depth_m - shoulder[1]) / direction[1]
    if not -config.max_overshoot_m <= along - length <= config.max_lean_m:
        return None
    point = shoulder + along * direction
    if (abs(point[0]) > board.width_m / 2 + config.margin_m
            or abs(point[2]) > board.height_m / 2 + config.margin_m):
        return None
    return point


def lean_along_arm(shoulder_m: np.ndarray, wrist_m: np.ndarray, arm_m: np.ndarray,
                   config: BoardLeanConfig = BoardLeanConfig(), arm_length_m: float | None = None) -> np.ndarray:
    """(3,) m, board frame: the trunk's lean that a known wrist shows (a hand-over's, ``wrist_m``)
    with the arm vector ``arm_m`` where the shoulder stood at the reach's start at ``shoulder_m``:
    the shoulder moved along the arm's own line (as ``board_point`` has it) by how far the wrist lies
    beyond the shoulder plus the arm along that line. None (zeros) where ``board_point`` would add
    none: the arm bent short of ``config.min_extension`` of ``arm_length_m`` (m; None: not known, no
    check), not pointing into the board, or the wrist short of the arm's tip or farther beyond it
    than ``config.max_lean_m`` (no lean carries the shoulder so far: the shoulder stands elsewhere)."""
    line = _reach_line(np.asarray(arm_m, np.float64), config, arm_length_m)
    if line is None:
        return np.zeros(3)
    length, direction = line
    beyond = float((np.asarray(wrist_m, np.float64) - np.asarray(shoulder_m, np.float64)) @ direction) - length
    return beyond * direction if 0.0 < beyond <= config.max_lean_m else np.zeros(3)


def _reach_line(arm: np.ndarray, config: BoardLeanConfig, arm_length_m: float | None
                ) -> tuple[float, np.ndarray] | None:
    """The arm vector's length (m) and (3,) unit direction where it could end a reach that leans: extended
    to ``config.min_extension`` of ``arm_length_m`` (m; None: not known, no check) and pointing into
    the board; None otherwise (or no arm vector at all)."""
    length = float(np.linalg.norm(arm))
    if not (np.isfinite(length) and length > 0):
        return None
    if arm_length_m is not None and length < config.min_extension * arm_length_m:
        return None
    direction = arm / length
    return None if direction[1] < config.min_into_board else (length, direction)


class BoardLean:
    """A stream's lean from the board: counts the samples at rest since the hand last moved and
    moves the wrist of a given shoulder onto the board's plane along the arm's line once the hand
    has stopped; nothing before the hand's first motion since the last reset (onset "none": the
    rest before the reach; with onset detection the gates alone keep a rest pose off the board)."""

    def __init__(self, board: Board = Board(), config: BoardLeanConfig = BoardLeanConfig()) -> None:
        self.board, self.config = board, config
        self.reset()

    def reset(self) -> None:
        """A new reach: its rest first."""
        self.still = 0  # consecutive samples at rest up to the current one
        self.moved = False  # whether the hand has moved since the reset

    def observe(self, values: np.ndarray) -> None:
        """One sample's (18,) IMU values: at rest or not (imureach.features.device.quiet_sample)."""
        self.observe_quiet(quiet_sample(values))

    def observe_quiet(self, quiet: bool) -> None:
        """One sample, whether both bands were at rest (a stream that has judged it already)."""
        self.moved = self.moved or not quiet
        self.still = self.still + 1 if quiet else 0

    def weight(self) -> float:
        """0 -> 1: how much of the board's lean the current sample takes."""
        if not self.moved:
            return 0.0
        return float(np.clip((self.still - self.config.still_samples) / self.config.ramp_samples, 0.0, 1.0))

    def wrist(self, shoulder_m: np.ndarray, wrist_m: np.ndarray, arm_length_m: float | None = None) -> np.ndarray:
        """(3,) m: ``wrist_m`` (the given shoulder plus the arm vector) moved towards the board's
        point by the current weight; unchanged where the hand moves or the line meets no reach's end
        (``arm_length_m``: the person's arm, upper arm + forearm, m; None: not known)."""
        weight = self.weight()
        if weight == 0.0:
            return wrist_m
        point = board_point(shoulder_m, wrist_m, self.board, self.config, arm_length_m)
        if point is None:
            return wrist_m
        return (wrist_m + weight * (point - wrist_m)).astype(np.asarray(wrist_m).dtype)


class RestShoulder:
    """A shoulder estimate held at its mean over a rest: the mean of the first ``samples`` added,
    then a running mean over about that many (a stream that keeps adding while the arm is still)."""

    def __init__(self, samples: int) -> None:
        if samples < 1:
            raise InputError(f"a rest of at least one sample, got {samples}")
        self.samples = samples
        self.reset()

    def reset(self) -> None:
        self.mean_m: np.ndarray | None = None  # (3,) m
        self.count = 0

    def add(self, shoulder_m: np.ndarray) -> None:
        self.count += 1
        shoulder = np.asarray(shoulder_m, np.float32)
        if self.mean_m is None:
            self.mean_m = shoulder.copy()
        else:
            self.mean_m = self.mean_m + np.float32(1.0 / min(self.count, self.samples)) * (shoulder - self.mean_m)
