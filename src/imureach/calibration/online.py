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

The arm's scale too: within a stance the shoulder stays put, so the differences between its
hand-overs' wrists are the differences of the person's arm vectors, which the model's estimates
give up to a scale (the person's arm over the training arm, and how the model's estimates are
pulled towards their mean). Every stance's hand-overs, centred on their own mean, fit that scale,
with a prior about the one the correction started from (``scale_prior_sd``), so that a stance of
one or two hand-overs leaves it near there. Opt-in (``learn_scale``): on the rendezvous study it
fits each person's arm in the right direction but below the scale the target model does best
with (docs/calibration.md).

Where the person wears the torso band, a move shows before its first hand-over when it turns the
trunk: each reach begins at rest, and the band's heading then (its magnetometer levelled by its
accelerometer) is compared with the current stance's; turned farther than
``new_stance_turn_deg``, the person has moved, and the correction goes back to the prior until a
hand-over measures the new stance. A stance kept seldom turns the trunk at rest from reach to reach
(1-2 deg median, 5-7 deg at the 99th percentile on simulated hand-over sessions of p1-p3, seeds 1, 3
and 2000; a rare reach up to 17 deg, about 1 in 100: that reach on the profile's correction, and the
stance measured afresh from its hand-over); a new stance turns it farther than 8 deg in about half
to four fifths of cases (a new facing direction, 12 deg SD, or a turned stance, 30-90 deg;
docs/simulator.md); a step to another place without a turn stays unseen until its hand-over.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.calibration.fit import ARM_SCALE_PRIOR_SD, scale_posterior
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
    # the arm vector's scale fitted to the hand-overs' differences within each stance (an armvec
    # model, correcting the shoulder), about the scale it started from, one SD of this fraction:
    # the population's spread of arm length over the training arm's (calibration.fit)
    learn_scale: bool = False
    scale_prior_sd: float = ARM_SCALE_PRIOR_SD
    # one hand-over's scatter per axis about the stance's shoulder plus the scaled arm vector: the
    # arm vector estimate's error (about 30 mm RMS), the grasp (10 mm) and, without a torso band,
    # the trunk's lean at the hand-over
    contact_sd_m: float = 0.035
    # the trunk's heading at a reach's start (the torso band at rest) turned farther than this from
    # the current stance's: a new stance (None: only hand-overs tell); above the 5-7 deg a kept
    # stance turns at its 99th percentile (see above)
    new_stance_turn_deg: float | None = 8.0
    # without a torso band, on a stream that adds the board's lean: a hand-over's wrist beyond the
    # current shoulder plus the arm vector, along the arm's line, is the trunk's lean (the board's
    # lean model, imureach.models.armvec.board_lean), so the shoulder it implies is where the
    # reach began, as the stream's estimates take it (False: the wrist less the arm vector, the
    # shoulder moved by that reach's lean)
    lean_along_arm: bool = True

    def __post_init__(self) -> None:
        if not 0 < self.new_stance_m < self.gate_m:
            raise InputError("online calibration: need 0 < new_stance_m < gate_m")
        if not (self.scale_prior_sd > 0 and self.contact_sd_m > 0):
            raise InputError("online calibration: need scale_prior_sd > 0 and contact_sd_m > 0")
        if self.new_stance_turn_deg is not None and not 0 < self.new_stance_turn_deg < 180:
            raise InputError("online calibration: new_stance_turn_deg must be from 0 to 180 deg, or None")


@dataclass(frozen=True)
class Update:
    accepted: bool
    new_stance: bool
    implied_m: np.ndarray  # (3,) m, what the contact implied
    value_m: np.ndarray | None  # (3,) m, the correction after it


class StanceTracker:
    """The correction from contacts: ``value_m`` is None until the first accepted contact (keep the
    prior, the calibrated profile or the model's own estimate, meanwhile). A contact is what it
    implies (``reached_m``), or, where the correction is the shoulder of an arm vector, the wrist
    (less the trunk's lean) and the model's arm vector at scale 1 (``arm_m``): it implies the
    shoulder ``reached_m - scale * arm_m``, and with ``config.learn_scale`` the contacts fit
    ``scale`` (starting at ``scale``)."""

    def __init__(self, prior_m, config: OnlineConfig = OnlineConfig(), value_m=None, scale: float = 1.0) -> None:
        self.prior_m = _xyz(prior_m, "prior_m")
        self.config = config
        self.value_m = None if value_m is None else _xyz(value_m, "value_m")
        self.prior_scale = self.scale = float(scale)
        # the current stance's contacts: (reached, arm); a profile's seed is one with no arm
        self._in_stance: list[tuple[np.ndarray, np.ndarray]] = [] if self.value_m is None else [
            (self.value_m, np.zeros(3))]
        self._seeded = self.value_m is not None
        self._closed = np.zeros(2)  # the finished stances' centred sums: arm . reached, arm . arm (m^2)
        self.accepted = 0
        self.rejected = 0
        self.stances = 0

    def add(self, reached_m, arm_m=None) -> Update:
        reached = _xyz(reached_m, "implied_m" if arm_m is None else "reached_m")
        arm = np.zeros(3) if arm_m is None else _xyz(arm_m, "arm_m")
        implied = reached - self.scale * arm
        if np.linalg.norm(implied - self.prior_m) > self.config.gate_m:
            self.rejected += 1
            return Update(False, False, implied, self.value_m)
        self.accepted += 1
        new = self.value_m is None or np.linalg.norm(implied - self.value_m) > self.config.new_stance_m
        if new:
            self.stances += 1
            self._closed += self._sums()
            self._in_stance, self._seeded = [], False
        self._in_stance.append((reached, arm))
        if self.config.learn_scale and arm_m is not None:
            self.scale = self._fitted_scale()
        self.value_m = np.mean([r - self.scale * a for r, a in self._in_stance], axis=0)
        return Update(True, new, implied, self.value_m)

    def forget(self) -> None:
        """The person has moved (seen otherwise than by a contact): no correction until the next
        contact, which begins a new stance; the scale keeps what the stances before fitted."""
        self._closed += self._sums()
        self._in_stance, self._seeded, self.value_m = [], False, None

    def _sums(self) -> np.ndarray:
        """The current stance's contacts' sums (about their mean) that fit the scale."""
        contacts = self._in_stance[1:] if self._seeded else self._in_stance
        if len(contacts) < 2:
            return np.zeros(2)
        reached, arm = (np.array(c) for c in zip(*contacts))
        reached, arm = reached - reached.mean(axis=0), arm - arm.mean(axis=0)
        return np.array([(arm * reached).sum(), (arm * arm).sum()])

    def _fitted_scale(self) -> float:
        # in units of the prior scale, so that its prior is about 1
        arm_reached, arm_arm = (self._closed + self._sums()) * np.array([self.prior_scale, self.prior_scale**2])
        relative = scale_posterior(arm_reached, arm_arm, self.config.scale_prior_sd, self.config.contact_sd_m)
        return float(np.clip(relative * self.prior_scale, 0.5, 2.0))


def heading_change_deg(before, after) -> float:
    """deg, counter-clockwise seen from above: how far the band turned about the vertical from the
    (9,) torso reading ``before`` to ``after`` (gyroscope, accelerometer m/s^2, magnetometer uT,
    sensor frame; TORSO_CHANNELS order), both at rest: the rotation between the attitudes their
    gravity and field give (TRIAD), about the vertical."""
    turn = _attitude(after) @ _attitude(before).T  # the band's rotation, world frame
    return float(np.degrees(np.arctan2(turn[1, 0] - turn[0, 1], turn[0, 0] + turn[1, 1])))


def _attitude(reading) -> np.ndarray:
    """(3, 3): the band's attitude from a reading at rest (rows: the world's east, north and up axes
    in the band's frame), by the ahrs package's e-compass."""
    from ahrs.common.orientation import ecompass  # on first use: a tenth of a second to import

    reading = np.asarray(reading, dtype=np.float64).reshape(-1)
    if reading.shape != (9,) or not np.isfinite(reading).all():
        raise InputError(f"a torso reading must be 9 finite values (gyroscope, accelerometer, magnetometer), "
                         f"got {reading.shape} values")
    if not np.linalg.norm(np.cross(reading[6:9], reading[3:6])) > 0:  # no east: no heading
        raise InputError("a torso reading with no gravity, no field, or the field along gravity has no heading")
    return ecompass(reading[3:6], reading[6:9], frame="ENU", representation="rotmat")


def _xyz(values, where: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64).reshape(-1)
    if array.shape != (3,) or not np.isfinite(array).all():
        raise InputError(f"{where} must be three finite numbers in m (x, y, z, board frame), got {values!r}")
    return array
