"""The robot's safe workspace (a box in the board frame) and the checks on incoming goals."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.errors import InputError

# A prediction farther than this from the board's centre is not a hand position (m): ignored.
SANE_RANGE_M = 3.0


@dataclass(frozen=True)
class Box:
    """An axis-aligned box, board frame, m."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not all(lo < hi for lo, hi in zip(self.low, self.high)):
            raise InputError(f"box: low {self.low} must be below high {self.high} on every axis")

    def clamp(self, point_m: np.ndarray) -> np.ndarray:
        return np.clip(point_m, self.low, self.high)

    def contains(self, points_m: np.ndarray, tolerance_m: float = 1e-9) -> np.ndarray:
        """(...,) bool for (..., 3) points."""
        points = np.asarray(points_m)
        return np.all((points >= np.subtract(self.low, tolerance_m)) & (points <= np.add(self.high, tolerance_m)),
                      axis=-1)

    def grown(self, margin_m: float) -> "Box":
        return Box(tuple(v - margin_m for v in self.low), tuple(v + margin_m for v in self.high))


@dataclass(frozen=True)
class Workspace:
    """Where the robot may go. Goals are clamped into ``goals``, the board's reachable front
    (the board spans x +/-0.35 m, z +/-0.30 m; the hand is in front of it at y < 0); the hand
    never leaves ``safe``, which is ``goals`` grown by ``margin_m`` (the joint-space path between
    two goals bows a little) and reaches back to the robot's home."""

    goals: Box = Box((-0.40, -0.20, -0.35), (0.40, 0.10, 0.35))
    margin_m: float = 0.05

    def __post_init__(self) -> None:
        if self.margin_m < 0:
            raise InputError(f"workspace margin_m must not be negative, got {self.margin_m}")

    @property
    def safe(self) -> Box:
        return self.goals.grown(self.margin_m)


def sane_position(value) -> np.ndarray | None:
    """(3,) float m if ``value`` is three finite numbers within SANE_RANGE_M of the origin, else None."""
    try:
        point = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if point.shape != (3,) or not np.all(np.isfinite(point)) or np.linalg.norm(point) > SANE_RANGE_M:
        return None
    return point
