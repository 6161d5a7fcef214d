"""A person's correction from calibration touches: each touch of a prompted cell tells where the
wrist was (the cell's centre, the hand's depth in front of the board); what the model saw of the
arm then gives the correction that touch implies (the shoulder, or an offset); their robust mean
is the person's correction.

Why robust: a touch of the wrong cell, or a reach that never reached, implies a correction far
from the others. ``GATE_M`` is about three times the spread of one good touch's implied value
(the arm-vector estimate's error, about 40 mm, and the hand's place inside the cell, up to 30 mm
from its centre), so good touches are never left out and a wrong cell (10 cm or more) is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.data.board import Board
from imureach.errors import InputError
from imureach.stream.predictor import StreamingPredictor

GATE_M = 0.12
HOLD_S = 0.15  # the hand rests at the touched cell at least this long before the episode ends
# A person's arm over the model's training arm before any touch: the population's spread (heights
# 1.50-1.95 m, each segment's ratio to height 3 % apart; imureach.sim.population), about 8 %, one SD
ARM_SCALE_PRIOR_SD = 0.08
# One touch's scatter per axis about where the person's arm vector puts it: the hand's place in
# the cell (up to 30 mm from its centre) and the arm vector estimate's error (about 30 mm RMS)
TOUCH_SD_M = 0.025
# Where a new person's shoulder stands on average, about where the model assumes it, one SD per
# axis (x, y, z), m, before any measure: upwards their shoulder's height, 0.818 of a stature from
# the population's 1.50-1.95 m (SD 0.13 m); towards the board their arm's reach to it at the
# population's spread of arm length (ARM_SCALE_PRIOR_SD of a 0.58 m arm); sideways the reaching
# shoulder's place, half the spread of shoulder breadth (about 20 mm) and of where one stands
PERSON_SD_M = (0.015, 0.046, 0.106)
# ... and with their height and arm measured: where they stand, the tape's centimetre on the arm,
# and the shoulder's height about 0.818 of stature (about 1 %, 17 mm)
MEASURED_PERSON_SD_M = (0.015, 0.015, 0.02)


@dataclass(frozen=True)
class RobustMean:
    value_m: np.ndarray  # (3,) m
    used: np.ndarray  # (N,) bool: within the gate of the median


def robust_mean(points_m: np.ndarray, gate_m: float = GATE_M) -> RobustMean:
    """The mean of the points within ``gate_m`` of their coordinate-wise median ((N, 3) m); with
    none within it (two points far apart), the median itself."""
    points_m = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if not len(points_m):
        raise InputError("no calibration touches to fit: touch at least one cell")
    median = np.median(points_m, axis=0)
    used = np.linalg.norm(points_m - median, axis=1) <= gate_m
    return RobustMean(points_m[used].mean(axis=0) if used.any() else median, used)


def arm_scale_from_touches(labels_m: np.ndarray, arms_m: np.ndarray, slope: float,
                           prior_sd: float = ARM_SCALE_PRIOR_SD, touch_sd_m: float = TOUCH_SD_M) -> float:
    """A person's arm over the model's training arm, from touches made in one stance: the wrist at
    touch k is the shoulder S plus the arm vector, so ``labels_m[k]`` ((K, 3) m, board frame, less
    any trunk lean the model estimates) = S + scale * slope * ``arms_m[k]`` ((K, 3) m: the model's
    arm vector at scale 1) + noise. The touches' differences remove S, the stance, which one
    stance's touches cannot tell from the person; ``slope`` (the model's ``touch_slope`` metric,
    imureach.train.armvec) undoes how its arm vectors are pulled towards their mean. The posterior
    mean with a normal prior about 1 (``prior_sd``), so that one touch, or touches of one cell,
    leave it there; kept within 0.5 to 2."""
    labels_m, arms_m = np.asarray(labels_m, np.float64).reshape(-1, 3), np.asarray(arms_m, np.float64).reshape(-1, 3)
    d_label, d_arm = labels_m - labels_m.mean(axis=0), slope * (arms_m - arms_m.mean(axis=0))
    return float(np.clip(scale_posterior(float((d_arm * d_label).sum()), float((d_arm**2).sum()), prior_sd,
                                         touch_sd_m), 0.5, 2.0))


def scale_posterior(arm_label_m2: float, arm_arm_m2: float, prior_sd: float = ARM_SCALE_PRIOR_SD,
                    touch_sd_m: float = TOUCH_SD_M) -> float:
    """The posterior mean of a scale r with a normal prior about 1 (``prior_sd``) where labels
    scatter about r times the arms by ``touch_sd_m`` per axis, from the sums over (stance-centred)
    contacts of the arm's dot products with the label (``arm_label_m2``) and with itself
    (``arm_arm_m2``), m^2."""
    precision = 1.0 / prior_sd**2
    return (arm_label_m2 / touch_sd_m**2 + precision) / (arm_arm_m2 / touch_sd_m**2 + precision)


def stance_weight(person_sd_m, stance_sd_m, touches: int, touch_sd_m: float = TOUCH_SD_M) -> np.ndarray:
    """(3,) how much ``touches`` touches made in one stance tell of the person, per axis: that
    stance's mean correction is the person's plus where the stance put the shoulder (``stance_sd_m``
    per axis about the person's: the model's own shoulder error) plus the touches' scatter
    (``touch_sd_m`` each), the person's lies ``person_sd_m`` per axis about the prior; the weight
    person^2 / (person^2 + stance^2 + touch^2 / touches) of the normal posterior mean. A stance the
    model places well tells much of the person; where stances scatter more than people do
    (sideways), little."""
    person, stance = np.square(np.asarray(person_sd_m, np.float64)), np.square(np.asarray(stance_sd_m, np.float64))
    return person / (person + stance + touch_sd_m**2 / max(1, touches))


def person_from_stance(stance_m, prior_m, weight) -> np.ndarray:
    """(3,) m: a person's correction in every stance, from the mean correction ``stance_m`` of
    touches made in one: ``prior_m`` moved towards it by ``weight`` (stance_weight) per axis."""
    prior_m = np.asarray(prior_m, dtype=np.float64)
    return prior_m + np.asarray(weight) * (np.asarray(stance_m, dtype=np.float64) - prior_m)


def touch_label(board: Board, cell: str, hand_depth_m: float) -> np.ndarray:
    """(3,) m, board frame: the wrist touching ``cell``'s centre, ``hand_depth_m`` in front of the board."""
    return board.cell_centre(cell) + np.array([0.0, -hand_depth_m, 0.0])


def implied_correction(predictor: StreamingPredictor, space: str, imu: np.ndarray, label_m: np.ndarray,
                       rate_hz: float, hold_s: float = HOLD_S, torso: np.ndarray | None = None) -> np.ndarray:
    """(3,) m: the shoulder (space "shoulder") or offset (space "offset") that makes the model's
    mean estimate over the touch's last ``hold_s`` ((T, 18) IMU values, from the reach's start;
    ``torso``: the same samples' (T, 9) sternum band readings, or None) equal its label. With the
    shoulder given as the origin, an armvec model's estimate is the arm vector itself, and, with
    the trunk's lean estimated, the lean since the touch's first sample: the shoulder implied is
    where it stood before the reach."""
    start = None if torso is None else torso[0]
    return np.asarray(label_m, dtype=np.float64) - held_estimate(predictor, space, imu, rate_hz, hold_s, torso,
                                                                 start)


def held_estimate(predictor: StreamingPredictor, space: str, imu: np.ndarray, rate_hz: float,
                  hold_s: float = HOLD_S, torso: np.ndarray | None = None, start: np.ndarray | None = None
                  ) -> np.ndarray:
    """(3,) m: the uncorrected estimate (the arm vector, for space "shoulder") over the last ``hold_s``;
    ``torso``: the same samples' (T, 9) sternum band readings, for a wrist model that reads it (None:
    its two-band path); ``start``: the (9,) reading at the reach's start, which a model's trunk lean
    is measured from (None: the predictor's current reach's)."""
    shoulder = np.zeros(3) if space == "shoulder" else None
    count = max(1, round(hold_s * rate_hz))
    sternum = [None] * count if torso is None else list(torso[-count:])
    held = np.array([predictor.wrist_estimate(values, shoulder, torso=t, start=start)
                     for values, t in zip(imu[-count:], sternum)])
    if not np.isfinite(held).all():
        raise InputError("the wrist model gave no estimate while the hand rested at the cell (a band absent, or "
                         "values out of range); touch the cell again")
    return held.mean(axis=0)
