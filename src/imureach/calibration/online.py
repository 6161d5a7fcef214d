"""Online self-calibration: every hand-over labels the wrist.

When the robot meets the hand, its own hand's place (joint state and kinematics) plus the
hand-over offset is where the person's wrist is. With what the model saw of the arm at that
moment, a contact implies a correction (the shoulder's place, or an offset), just as a
calibration touch does. A person keeps a stance for a block of hand-overs and then moves, so the
correction follows the current stance: the mean of the contacts since the last move, a new stance
begun by a contact that disagrees with that mean by more than ``new_stance_m``.

Robust and bounded: a contact implying a correction farther than ``gate_m`` from the prior (the
calibrated profile, else the model's training mean) is an outlier (the robot touched something
else, or the label was wrong) and changes nothing; an accepted one moves the correction at most
``gate_m`` from the prior, and a single bad contact lasts only until the next good one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.errors import InputError


@dataclass(frozen=True)
class OnlineConfig:
    # the shoulder's place (or a whole-person offset) differs from the prior by the stance (73 mm
    # RMS on the default campaign, up to 0.2 m turned and stepped back) and the body (p3's
    # shoulder is 14 cm below p1's): farther than this is not the person
    gate_m: float = 0.30
    # one contact's implied correction scatters by the arm-vector estimate's error (about 40 mm)
    # and the trunk's lean at the hand-over: more than twice that is a move
    new_stance_m: float = 0.09
    # from the first hand-over on, the arm vector scaled by the model's touch slope too (an armvec
    # model that records it; imureach.calibration.apply.OnlineCorrection): a hand-over fixes the
    # shoulder where the hand was, and the next reach's wrist is that hand-over's plus the change
    # of the arm vector, which the model's estimates understate by that slope
    slope_after_contact: bool = True

    def __post_init__(self) -> None:
        if not 0 < self.new_stance_m < self.gate_m:
            raise InputError("online calibration: need 0 < new_stance_m < gate_m")


@dataclass(frozen=True)
class Update:
    accepted: bool
    new_stance: bool
    implied_m: np.ndarray  # (3,) m, what the contact implied
    value_m: np.ndarray | None  # (3,) m, the correction after it


class StanceTracker:
    """The correction from contacts: ``value_m`` is None until the first accepted contact (keep the
    prior, the calibrated profile or the model's own estimate, meanwhile)."""

    def __init__(self, prior_m, config: OnlineConfig = OnlineConfig(), value_m=None) -> None:
        self.prior_m = _xyz(prior_m, "prior_m")
        self.config = config
        self.value_m = None if value_m is None else _xyz(value_m, "value_m")
        self._in_stance: list[np.ndarray] = [] if self.value_m is None else [self.value_m]
        self.accepted = 0
        self.rejected = 0
        self.stances = 0

    def add(self, implied_m) -> Update:
        implied = _xyz(implied_m, "implied_m")
        if np.linalg.norm(implied - self.prior_m) > self.config.gate_m:
            self.rejected += 1
            return Update(False, False, implied, self.value_m)
        self.accepted += 1
        new = self.value_m is None or np.linalg.norm(implied - self.value_m) > self.config.new_stance_m
        if new:
            self.stances += 1
            self._in_stance = []
        self._in_stance.append(implied)
        self.value_m = np.mean(self._in_stance, axis=0)
        return Update(True, new, implied, self.value_m)


def _xyz(values, where: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64).reshape(-1)
    if array.shape != (3,) or not np.isfinite(array).all():
        raise InputError(f"{where} must be three finite numbers in m (x, y, z, board frame), got {values!r}")
    return array
