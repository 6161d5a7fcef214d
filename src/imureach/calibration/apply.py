"""A profile on a running predictor, and a profile from touches."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import numpy as np

from imureach.calibration.fit import (
    GATE_M,
    MEASURED_PERSON_SD_M,
    PERSON_SD_M,
    arm_scale_from_touches,
    held_estimate,
    implied_correction,
    person_from_stance,
    robust_mean,
    stance_weight,
    touch_label,
)
from imureach.calibration.online import OnlineConfig, StanceTracker, Update, heading_change_deg
from imureach.calibration.profile import Profile, Touch, check_profile, sloped_scale, space_for, wrist_of
from imureach.data.board import Board
from imureach.models.checkpoint import Checkpoint
from imureach.models.registry import model_kind
from imureach.stream.predictor import StreamingPredictor


def apply_correction(predictor: StreamingPredictor, space: str, value_m) -> None:
    """From the next sample on: the shoulder given (space "shoulder") or the offset added; a None
    value goes back to the model's own estimate."""
    if space == "shoulder":
        predictor.set_shoulder(value_m)
    else:
        predictor.set_offset(value_m)


def apply_profile(predictor: StreamingPredictor, profile: Profile, checkpoint: Checkpoint,
                  participant: str | None = None, where: str = "the profile") -> None:
    """Check ``profile`` against the predictor's model (and ``participant``), then apply it."""
    check_profile(profile, checkpoint, participant, where)
    predictor.set_arm_scale(profile.streamed_arm_scale)
    apply_correction(predictor, profile.space, profile.value_m)


# the shoulder's height above the floor, standing, as a fraction of body height (Drillis & Contini)
SHOULDER_HEIGHT_FRACTION = 0.818


def training_body_of(wrist: Checkpoint) -> list[float] | None:
    """The training episodes' mean body of an armvec model without body inputs (None otherwise:
    a body-input model reads the person's own, and checkpoints made before do not record it)."""
    trained = wrist.metrics.get("training_body_m") if isinstance(wrist.metrics, dict) else None
    if not model_kind(wrist.kind).takes_shoulder or model_kind(wrist.kind).takes_body(wrist.model.config):
        return None
    return trained or None


def arm_scale_for(checkpoint: Checkpoint, body_m) -> float:
    """A person's arm (upper arm + forearm) over the training episodes' mean arm: the arm vector's
    scale for them, from ``body_m`` (height, upper arm, forearm, m); 1 where the model cannot use it
    (training_body_of)."""
    trained = training_body_of(wrist_of(checkpoint))
    if body_m is None or trained is None:
        return 1.0
    return float((body_m[1] + body_m[2]) / (trained[1] + trained[2]))


def height_shift_for(checkpoint: Checkpoint, body_m) -> np.ndarray:
    """(3,) m: how much higher the person's shoulder stands than the training body's, standing
    (SHOULDER_HEIGHT_FRACTION of the heights' difference); zero where the model cannot use it."""
    trained = training_body_of(wrist_of(checkpoint))
    if body_m is None or trained is None:
        return np.zeros(3)
    return np.array([0.0, 0.0, SHOULDER_HEIGHT_FRACTION * (body_m[0] - trained[0])])


def profile_from_body(checkpoint: Checkpoint, participant: str, body_m, space: str | None = None) -> Profile:
    """A profile from the person's measures alone: the arm scale, and the shoulder's height as an
    offset (or, for ``space`` "shoulder", the model's training mean shoulder moved by it)."""
    wrist = wrist_of(checkpoint)
    space = space_for(wrist, space)
    value = body_correction(checkpoint, space, body_m)
    return Profile(participant=participant, model_hash=wrist.model_hash, wrist_kind=wrist.kind, space=space,
                   value_m=_tuple(value) if np.any(value) else None,
                   body_m=None if body_m is None else _tuple(body_m), arm_scale=arm_scale_for(checkpoint, body_m),
                   body_source=None if body_m is None else "measured")


def body_correction(checkpoint: Checkpoint, space: str, body_m) -> np.ndarray:
    """(3,) m: the correction a body gives (``body_m`` None: none): the shoulder's height shift, as
    an offset, or added to the model's training mean shoulder (space "shoulder")."""
    shift = height_shift_for(checkpoint, body_m)
    return shift if space == "offset" else prior_of(checkpoint, "shoulder") + shift


def prior_of(checkpoint: Checkpoint, space: str) -> np.ndarray:
    """(3,) m: the correction a model assumes with no profile: its training mean shoulder (space
    "shoulder"), or no offset."""
    wrist = wrist_of(checkpoint)
    if space == "offset":
        return np.zeros(3)
    return wrist.model.shoulder_mean.detach().cpu().numpy().astype(np.float64)


def fit_profile(predictor: StreamingPredictor, checkpoint: Checkpoint, participant: str,
                touches: Sequence[tuple[str, np.ndarray]], rate_hz: float, board: Board = Board(),
                hand_depth_m: float = 0.045, body_m=None, gate_m: float = GATE_M, space: str | None = None,
                fit_body: bool = False) -> Profile:
    """The profile of ``participant`` from touches: (cell, (T, 18) IMU values of the reach to it and
    the hold there) each, or (cell, IMU values, (T, 9) sternum band readings or None) where the
    third band was worn (a model that reads it estimates with it). ``predictor`` runs
    ``checkpoint``; it is left as it was but for its mount (a model in the mount's frames), which
    learns from the touches' samples at rest first: the touches are read by the mount a stream of
    the same donning holds, so the correction is the one that stream needs.

    An armvec model's touches are read as hand-overs are (armvec_profile): the person's correction
    in every stance from touches made in one. Any other model: the touches' robust mean correction."""
    wrist = wrist_of(checkpoint)
    space = space_for(wrist, space)
    touches = [(touch[0], touch[1], touch[2] if len(touch) > 2 else None) for touch in touches]
    labels = [touch_label(board, cell, hand_depth_m) for cell, _, _ in touches]
    for _, imu, _ in touches:
        predictor.learn_mount(imu)
    if model_kind(wrist.kind).takes_shoulder:
        return armvec_profile(predictor, checkpoint, participant, touches, labels, rate_hz, hand_depth_m, body_m,
                              gate_m, space, fit_body)
    implied = _implied(predictor, space, touches, labels, rate_hz, 1.0)
    fit = robust_mean(implied, gate_m)
    return Profile(
        participant=participant, model_hash=wrist.model_hash, wrist_kind=wrist.kind, space=space,
        value_m=_tuple(fit.value_m) if fit.used.any() else None,  # touches that disagree: none
        touches=_touch_records(touches, labels, implied, fit.used),
        body_m=None if body_m is None else _tuple(body_m), body_source=None if body_m is None else "measured",
        hand_depth_m=hand_depth_m, updated_unix_s=time.time())


def armvec_profile(predictor: StreamingPredictor, checkpoint: Checkpoint, participant: str, touches: list,
                   labels: list[np.ndarray], rate_hz: float, hand_depth_m: float, body_m, gate_m: float, space: str,
                   fit_body: bool) -> Profile:
    """An armvec model's profile from touches made in one stance (fit_profile). The arm scale: the
    person's measures' (``body_m``), or with ``fit_body`` the one the touches' differences measure
    (calibration.fit.arm_scale_from_touches), else 1. Each touch is read as a hand-over is: the arm
    vector at that scale times the model's touch slope (its estimates understate the arm's changes),
    and, for a shoulder without the torso band, less the trunk's lean the stream adds at the board
    (judged from the body's shoulder). Their robust mean, ``touched_m``, is that stance's correction;
    the profile's ``value_m`` is the person's in every stance: the body's correction (the measures',
    else none) moved towards the stance's by how much one stance tells of the person
    (calibration.fit.person_from_stance; the model's own shoulder error is the stance's scatter). A
    body fitted from touches: the arm's segments at that scale, the height where that correction
    puts the shoulder."""
    wrist = wrist_of(checkpoint)
    slope = touch_slope_of(wrist)
    scale, source = arm_scale_for(checkpoint, body_m), None if body_m is None else "measured"
    if body_m is None and fit_body and slope is not None:
        scale, source = _arm_scale_of_touches(predictor, space, touches, labels, rate_hz, gate_m, slope), "touches"
    prior = body_correction(checkpoint, space, body_m)
    spread = MEASURED_PERSON_SD_M if _measures_apply(wrist, space, body_m) else PERSON_SD_M
    stance = _stance_sd_m(wrist)
    implied = _implied(predictor, space, touches, labels, rate_hz, sloped_scale(scale, slope), prior)
    fit = robust_mean(implied, gate_m)
    used = int(fit.used.sum())  # none: the touches disagree (their median is no stance), the prior stays
    value = person_from_stance(fit.value_m, prior, stance_weight(spread, stance, used) if used else np.zeros(3))
    if source == "touches":
        body_m = _body_of_touches(wrist, scale, value[2] - prior[2])
    return Profile(participant=participant, model_hash=wrist.model_hash, wrist_kind=wrist.kind, space=space,
                   value_m=_tuple(value), touched_m=_tuple(fit.value_m), touch_slope=slope,
                   touches=_touch_records(touches, labels, implied, fit.used),
                   body_m=None if body_m is None else _tuple(body_m), body_source=source, arm_scale=scale,
                   hand_depth_m=hand_depth_m, updated_unix_s=time.time())


def _arm_scale_of_touches(predictor: StreamingPredictor, space: str, touches: list, labels: list[np.ndarray],
                          rate_hz: float, gate_m: float, slope: float) -> float:
    """The person's arm over the training arm, from touches' differences: a touch far from the
    others' stance (a wrong cell) left out first, at the training arm's scale."""
    used = robust_mean(_implied(predictor, space, touches, labels, rate_hz, 1.0), gate_m).used
    arms, leans = zip(*(_arm_and_lean(predictor, imu, rate_hz, torso, None if torso is None else torso[0])
                        for _, imu, torso in touches))  # a touch's lean: since its reach's first sample
    arms, reached = np.array(arms), np.array(labels) - np.array(leans)
    return arm_scale_from_touches(reached[used], arms[used], slope)


def _body_of_touches(wrist: Checkpoint, scale: float, shoulder_up_m: float) -> tuple[float, float, float]:
    """(height, upper arm, forearm) m: the training body's arm at ``scale``, and its height moved by
    ``shoulder_up_m`` of the shoulder's (SHOULDER_HEIGHT_FRACTION of the height's change)."""
    height, upper, forearm = training_body_of(wrist)
    return height + shoulder_up_m / SHOULDER_HEIGHT_FRACTION, scale * upper, scale * forearm


def _measures_apply(wrist: Checkpoint, space: str, body_m) -> bool:
    """Whether the person's measures correct the model's estimates: through the profile (a recorded
    training body), or read by the model itself (body inputs) where its own shoulder is kept."""
    if body_m is None:
        return False
    reads_body = model_kind(wrist.kind).takes_body(wrist.model.config)
    return training_body_of(wrist) is not None or (reads_body and space == "offset")


def _stance_sd_m(wrist: Checkpoint) -> np.ndarray:
    """(3,) m: how far one stance's shoulder lies from where the armvec model puts it, per axis (its
    shoulder estimate's error on held-out sessions, or the training spread without that head)."""
    return wrist.model.shoulder_std.detach().cpu().numpy().astype(np.float64)


def _implied(predictor: StreamingPredictor, space: str, touches: list, labels: list[np.ndarray], rate_hz: float,
             scale: float, lean_from_m=None) -> np.ndarray:
    """(K, 3) m: the correction each touch implies with the arm vector at ``scale``; with
    ``lean_from_m`` (a shoulder, space "shoulder"), a touch without the torso band less the trunk's
    lean the stream adds beyond that shoulder at the board, as a hand-over's is
    (OnlineCorrection.learn)."""
    saved = predictor.arm_scale
    predictor.set_arm_scale(scale)
    try:
        implied = np.array([implied_correction(predictor, space, imu, label, rate_hz, torso=torso)
                            for (_, imu, torso), label in zip(touches, labels)])
    finally:
        predictor.set_arm_scale(saved)
    if space == "shoulder" and lean_from_m is not None:
        for k, ((_, _, torso), label) in enumerate(zip(touches, labels)):
            if _lean_from_board(predictor, torso):  # the held estimate: the scaled arm vector
                implied[k] -= predictor.lean_along_arm(lean_from_m, label, (label - implied[k]) / scale, scale)
    return implied


def _lean_from_board(predictor: StreamingPredictor, torso) -> bool:
    """Whether the stream's trunk lean for a hold with these torso readings (None: no band) is the
    board's, not the band's: so a touch's or hand-over's wrist carries it along the arm."""
    return torso is None or not predictor.leans_by_torso


def _arm_and_lean(predictor: StreamingPredictor, imu: np.ndarray, rate_hz: float, torso: np.ndarray | None,
                  start: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """(3,) m each: an arm vector (at scale 1) and the trunk's lean since ``start`` (the (9,) torso
    reading the lean is measured from; None: the predictor's current reach's start), over the hold.
    The estimate with the shoulder at the origin is lean + scale * arm vector: its values at scales
    1 and 2 give both."""
    saved = predictor.arm_scale
    try:
        predictor.set_arm_scale(1.0)
        one = held_estimate(predictor, "shoulder", imu, rate_hz, torso=torso, start=start)
        predictor.set_arm_scale(2.0)
        two = held_estimate(predictor, "shoulder", imu, rate_hz, torso=torso, start=start)
    finally:
        predictor.set_arm_scale(saved)
    return two - one, 2.0 * one - two


def touch_slope_of(wrist: Checkpoint) -> float | None:
    """The model's touch slope (imureach.train.armvec.touch_slope), where it can fit a body from
    touches: an armvec model without body inputs that records its training body; None otherwise."""
    if training_body_of(wrist) is None or not isinstance(wrist.metrics, dict):
        return None
    slope = (wrist.metrics.get("touch_slope") or {}).get("slope")
    return float(slope) if isinstance(slope, (int, float)) and 0.5 <= slope <= 2.0 else None


def _touch_records(touches: list, labels: list[np.ndarray], implied: np.ndarray, used: np.ndarray
                   ) -> tuple[Touch, ...]:
    return tuple(Touch(cell, _tuple(label), _tuple(value), bool(ok))
                 for (cell, _, _), label, value, ok in zip(touches, labels, implied, used))


def with_value(profile: Profile, value_m, accepted: int, rejected: int, space: str | None = None,
               arm_scale: float | None = None) -> Profile:
    """The profile after online updates: the new correction (in ``space``, default the profile's)
    and the contacts counted; ``arm_scale``: the arm vector's scale the new correction goes with
    (the hand-overs'), kept as the profile's touch slope over its arm scale, so that a stream that
    loads it runs it so. A correction in another space than the touches' leaves their stance's
    (touched_m) behind."""
    space = space or profile.space
    changes = {} if arm_scale is None else {"touch_slope": float(np.clip(arm_scale / profile.arm_scale, 0.5, 2.0))}
    if space != profile.space:
        changes["touched_m"] = None
    return dataclasses.replace(profile, value_m=None if value_m is None else _tuple(value_m), space=space,
                               contacts=profile.contacts + accepted,
                               rejected_contacts=profile.rejected_contacts + rejected, updated_unix_s=time.time(),
                               **changes)


def online_space(wrist: Checkpoint) -> str:
    """Where hand-overs correct a model: the shoulder's place for one that takes it (a hand-over
    measures the current stance, and the shoulder is what a stance moves), else an offset."""
    return space_for(wrist, "shoulder" if model_kind(wrist.kind).takes_shoulder else "offset")


class OnlineCorrection:
    """A participant's correction on a running predictor: the profile's (the person's offset, from
    touches) until the first hand-over, then the current stance's, from the hand-overs."""

    def __init__(self, predictor: StreamingPredictor, checkpoint: Checkpoint, profile: Profile | None,
                 config: OnlineConfig = OnlineConfig()) -> None:
        self.predictor, self.profile, self.config = predictor, profile, config
        self.moves = 0  # stances left as the torso band saw (reach_started)
        self._reach_rest: np.ndarray | None = None  # (9,) the torso at the current reach's start
        self._stance_rest: np.ndarray | None = None  # (9,) and at the current stance's last hand-over's
        self.space = online_space(wrist_of(checkpoint))
        value = None if profile is None else profile.value_m
        same = profile is not None and profile.space == self.space
        prior = prior_of(checkpoint, self.space)
        if value is not None:
            # a profile in another space than the hand-overs' is an offset (a shoulder needs an armvec model)
            prior = np.asarray(value) if same else prior + np.asarray(value)
        scale = 1.0 if profile is None else profile.arm_scale  # the person's arm over the training arm
        slope = touch_slope_of(wrist_of(checkpoint)) if config.slope_after_contact else None
        contact_scale = sloped_scale(scale, slope)  # from the first hand-over
        # the tracker's scale: the arm vector's from the first hand-over on (fitted with config.learn_scale)
        self.tracker = StanceTracker(prior, config, value_m=value if same else None, scale=contact_scale)
        self._apply_profile()

    def _apply_profile(self) -> None:
        """The correction before any hand-over of a stance: the profile's, else the model's own."""
        if self.profile is not None:
            self.predictor.set_arm_scale(self.profile.streamed_arm_scale)
            apply_correction(self.predictor, self.profile.space, self.profile.value_m)
        elif self.space == "shoulder":
            self.predictor.set_arm_scale(1.0)

    def reach_started(self, rest_torso) -> bool:
        """A reach begins, the torso band reading ``rest_torso`` at rest before it ((9,), or (K, 9)
        readings averaged; None or absent: no band): turned farther than the config's
        ``new_stance_turn_deg`` from the current stance's hand-overs, the person has moved, and the
        correction goes back to the profile's (or the model's own) until the next hand-over.
        Returns whether it did."""
        self._reach_rest = _rest_reading(rest_torso)
        limit = self.config.new_stance_turn_deg
        if (limit is None or self._reach_rest is None or self._stance_rest is None
                or self.tracker.value_m is None
                or abs(heading_change_deg(self._stance_rest, self._reach_rest)) <= limit):
            return False
        self.tracker.forget()
        self._stance_rest = None
        self.moves += 1
        self.predictor.set_offset(None)
        if self.space == "shoulder":
            self.predictor.set_shoulder(None)
        self._apply_profile()
        return True

    def learn(self, wrist_m, values: np.ndarray, torso: np.ndarray | None = None) -> Update:
        """A hand-over: the wrist was at ``wrist_m`` ((3,) m, board frame) when the band sent
        ``values``, (18,) IMU values or the (K, 18) of the hold up to it (their estimates averaged
        over its last calibration.fit.HOLD_S), and, with the third band, ``torso`` ((9,) or (K, 9),
        None: none)."""
        sternum = None if torso is None else np.atleast_2d(np.asarray(torso))
        values = np.atleast_2d(np.asarray(values))
        wrist = np.asarray(wrist_m, dtype=np.float64)
        if self.space == "shoulder":  # the wrist less the trunk's lean, and the arm vector at scale 1
            arm, lean = _arm_and_lean(self.predictor, values, self.predictor.sample_rate_hz, sternum, None)
            if _lean_from_board(self.predictor, sternum) and self.config.lean_along_arm:
                lean = self.predictor.lean_along_arm(self._shoulder_now(), wrist, arm, self.tracker.scale)
            update = self.tracker.add(wrist - lean, arm)
        else:
            update = self.tracker.add(wrist - held_estimate(self.predictor, self.space, values,
                                                            self.predictor.sample_rate_hz, torso=sternum))
        if update.accepted:
            self._stance_rest = self._reach_rest if self._reach_rest is not None else self._stance_rest
            self.predictor.set_offset(None)  # the stance's correction holds all the person's
            if self.space == "shoulder":
                self.predictor.set_arm_scale(self.tracker.scale)
            apply_correction(self.predictor, self.space, self.tracker.value_m)
        return update

    def _shoulder_now(self) -> np.ndarray:
        """(3,) m: the shoulder the stream takes now: the stance's, else the prior (the profile's, or
        the model's training mean)."""
        return self.tracker.value_m if self.tracker.value_m is not None else self.tracker.prior_m


def _rest_reading(torso) -> np.ndarray | None:
    """(9,) the mean of a reach's rest readings ((9,) or (K, 9); rows with a gap left out), None
    where there are none."""
    if torso is None:
        return None
    readings = np.atleast_2d(np.asarray(torso, dtype=np.float64))
    whole = readings[np.isfinite(readings).all(axis=1)]
    return whole.mean(axis=0) if len(whole) else None


def _tuple(values) -> tuple[float, float, float]:
    return tuple(float(v) for v in np.asarray(values).reshape(3))
