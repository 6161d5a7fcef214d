"""A person's body from calibration touches, against the simulator's truth: the touches' differences
measure the arm's length whatever the stance; one touch leaves the prior; a model's touch slope is
what the fit divides out."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from imureach.calibration.apply import SHOULDER_HEIGHT_FRACTION, fit_profile
from imureach.calibration.fit import arm_scale_from_touches, touch_label
from imureach.calibration.profile import read_profile, to_json, write_profile
from imureach.data.board import Board
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.sim.config import PAPER_PARTICIPANTS
from imureach.sim.reaches import study_reaches
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.train.armvec import touch_slope
from imureach.train.data import episode_arrays, split_by_session

TRAINING_ARM_M = 0.29 + 0.285  # p1's, the small campaign's only body


def _arm(name: str) -> float:
    person = PAPER_PARTICIPANTS[name]
    return person.upper_arm_m + person.forearm_m


def _five_touches(name: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The first five reaches of a hand-over session of ``name`` (one stance), each labelled by its
    cell's centre as calibration labels it (the hand lands 1-6 cm from it), the trunk's lean removed
    as a torso model's estimate removes it; and a perfect arm vector of the training body's length
    (the person's scaled to it), pulled 10 % towards its mean as a trained model's is."""
    reaches = study_reaches(name, 5, seed, "handover")
    end = slice(-9, None)
    lean = reaches.shoulder[:, end].mean(axis=1) - reaches.shoulder[:, 0]
    true_arm = reaches.wrist[:, end].mean(axis=1) - reaches.shoulder[:, end].mean(axis=1)
    model_arm = true_arm * TRAINING_ARM_M / _arm(name)
    pulled = model_arm.mean(axis=0) + (model_arm - model_arm.mean(axis=0)) / 1.1
    labels = np.array([touch_label(Board(), str(cell), 0.045) for cell in reaches.cells]) - lean
    return labels, pulled


def test_five_touches_measure_the_persons_arm_within_10_percent() -> None:
    # ten sessions of each participant: the arm scale's error stays under 10 % (about 4 % on average:
    # the hand's place in the cell is the noise, and the prior pulls towards the training arm), for
    # the unseen people under half of what assuming the training arm costs
    for name in ("p1", "p2", "p3"):
        scale = _arm(name) / TRAINING_ARM_M
        errors = np.array([arm_scale_from_touches(*_five_touches(name, seed), slope=1.1) - scale
                           for seed in range(2000, 2010)])
        assert np.abs(errors).max() < 0.10 and np.abs(errors).mean() < 0.05, (name, errors)
        if name != "p1":
            assert np.abs(errors).mean() < 0.5 * abs(scale - 1.0), (name, errors)
    # with the slope ignored the arm comes out about 10 % too long
    labels, arms = _five_touches("p1", 2000)
    assert arm_scale_from_touches(labels, arms, slope=1.0) > 1.05


def test_one_touch_or_one_cell_leaves_the_prior() -> None:
    arms = np.array([[0.1, 0.4, 0.2], [0.3, 0.4, -0.1]])
    assert arm_scale_from_touches(arms[:1] + 0.2, arms[:1], slope=1.0) == 1.0
    assert arm_scale_from_touches(np.repeat(arms[:1] * 1.3, 4, axis=0), np.repeat(arms[:1], 4, axis=0), 1.0) == 1.0
    # touches of a 30 % longer arm, exactly: the mean of the data's 1.3 and the prior's 1, weighted by
    # their precisions (the arm vectors' spread over the touch's scatter, 25 mm per axis; 1 / 0.08^2)
    spread = np.array([[0.3, 0.4, 0.2], [-0.3, 0.4, 0.2], [0.3, 0.4, -0.2], [-0.3, 0.4, -0.2]])
    data, prior = 4 * (0.3**2 + 0.2**2) / 0.025**2, 1 / 0.08**2
    fitted = arm_scale_from_touches(1.3 * spread + [0.1, -0.2, 1.4], spread, slope=1.0)
    assert fitted == pytest.approx((data * 1.3 + prior) / (data + prior))
    # touches twice as far apart pull it closer to the data's
    assert fitted < arm_scale_from_touches(2.6 * spread, 2 * spread, slope=1.0) < 1.3


def test_the_touch_slope_is_the_fit_of_true_changes_on_the_models(tiny_armvec: Checkpoint, written_dataset) -> None:
    metric = tiny_armvec.metrics["touch_slope"]
    assert metric["hold_frames"] == 9 and metric["episodes"] > 0 and np.isfinite(metric["slope"])
    arrays = episode_arrays(written_dataset, "train")
    shoulder = written_dataset.frames(("shoulder_x", "shoulder_y", "shoulder_z"), "train").astype(np.float32)
    _, val = split_by_session(dataclasses.replace(arrays, wrist=arrays.wrist - shoulder), 1)
    _, val_shoulder = split_by_session(dataclasses.replace(arrays, wrist=shoulder), 1)
    model, hold = tiny_armvec.model, metric["hold_frames"]
    assert touch_slope(model, val, val_shoulder.wrist, hold)["slope"] == pytest.approx(metric["slope"], rel=1e-6)
    # a model whose arm vectors are half as far apart has twice the slope
    original = model.arm_vector
    try:
        model.arm_vector = lambda samples: 0.5 * original(samples)
        halved = touch_slope(model, val, val_shoulder.wrist, hold)["slope"]
        assert halved == pytest.approx(2 * metric["slope"], rel=1e-5)
    finally:
        del model.arm_vector


@pytest.fixture()
def armvec(tiny_armvec: Checkpoint, tmp_path: Path) -> Checkpoint:
    """A copy of the tiny armvec model (its metrics may be changed), with a plausible touch slope."""
    copy = load_checkpoint(save_checkpoint(tiny_armvec, tmp_path / "armvec"))
    copy.metrics["touch_slope"] = {"slope": 1.1, "episodes": 42, "hold_frames": 9}
    return copy


def _touches(name: str, count: int) -> list[tuple[str, np.ndarray]]:
    reaches = study_reaches(name, count, 2000, "handover")
    return [(str(reaches.cells[e]), reaches.imu[e]) for e in range(count)]


def _touch_offsets(predictor: StreamingPredictor, touches: list, scale: float) -> np.ndarray:
    """(K, 3) m: each touch's label less the model's estimate over its hold, the arm vector at ``scale``."""
    from imureach.calibration.fit import held_estimate

    saved = predictor.arm_scale
    predictor.set_arm_scale(scale)
    try:
        return np.array([touch_label(Board(), cell, 0.045) - held_estimate(predictor, "offset", imu, 60.0)
                         for cell, imu in touches])
    finally:
        predictor.set_arm_scale(saved)


def test_touches_are_read_as_hand_overs_and_give_the_person_in_every_stance(armvec: Checkpoint,
                                                                           tmp_path: Path) -> None:
    from imureach.calibration.fit import PERSON_SD_M, stance_weight

    predictor = StreamingPredictor(armvec, PredictorConfig(onset="none"))
    touches = _touches("p2", 5)
    plain = fit_profile(predictor, armvec, "p2", touches, 60.0, gate_m=1.0)
    assert plain.body_source is None and plain.arm_scale == 1.0 and plain.touch_slope == 1.1
    assert predictor.arm_scale == 1.0  # the predictor left as it was
    # each touch read with the arm vector at the slope's scale, as a hand-over is; their mean is the stance's
    implied = _touch_offsets(predictor, touches, 1.1)
    assert np.allclose([t.implied_m for t in plain.touches], implied, atol=1e-6)
    assert np.allclose(plain.touched_m, implied.mean(axis=0), atol=1e-6)
    # the person's: no offset moved towards the stance's by the weight the model's own shoulder error gives
    weight = stance_weight(PERSON_SD_M, armvec.model.shoulder_std.numpy(), 5)
    assert np.allclose(plain.value_m, weight * np.array(plain.touched_m), atol=1e-6)
    assert np.all((weight > 0) & (weight < 1))
    # the stream runs that correction with the arm vector at the slope's scale, until a hand-over too
    from imureach.calibration.apply import OnlineCorrection, apply_profile

    assert plain.streamed_arm_scale == pytest.approx(1.1)
    apply_profile(predictor, plain, armvec, "p2")
    assert predictor.arm_scale == pytest.approx(1.1) and np.allclose(predictor.offset_m, plain.value_m)
    predictor.set_arm_scale(1.0)
    OnlineCorrection(predictor, armvec, plain)
    assert predictor.arm_scale == pytest.approx(1.1)
    predictor.set_arm_scale(1.0)
    predictor.set_offset(None)
    profile = fit_profile(predictor, armvec, "p2", touches, 60.0, gate_m=1.0, fit_body=True)
    trained = np.array(armvec.metrics["training_body_m"])
    assert profile.body_source == "touches" and profile.touch_slope == 1.1
    assert np.allclose(profile.body_m[1:], profile.arm_scale * trained[1:], atol=1e-6)  # the training arm's proportions
    # the height where the correction puts the shoulder (0.818 of the height's change)
    assert profile.body_m[0] == pytest.approx(trained[0] + profile.value_m[2] / SHOULDER_HEIGHT_FRACTION, abs=1e-6)
    assert len(profile.touches) == 5 and all(t.used for t in profile.touches)
    assert to_json(read_profile(write_profile(profile, tmp_path / "p2.json"))) == to_json(profile)
    # one touch says nothing of the arm: the training arm
    one = fit_profile(predictor, armvec, "p2", _touches("p2", 1), 60.0, fit_body=True)
    assert one.arm_scale == 1.0 and np.allclose(one.body_m[1:], trained[1:])


def test_measures_leave_the_touches_less_to_say_and_without_a_slope_the_arm_keeps_its_scale(
        armvec: Checkpoint) -> None:
    from imureach.calibration.apply import profile_from_body
    from imureach.calibration.fit import MEASURED_PERSON_SD_M, PERSON_SD_M, stance_weight

    predictor = StreamingPredictor(armvec, PredictorConfig(onset="none"))
    touches = _touches("p3", 5)
    body = (1.58, 0.25, 0.247)
    plain = fit_profile(predictor, armvec, "p3", touches, 60.0, gate_m=1.0)
    measured = fit_profile(predictor, armvec, "p3", touches, 60.0, body_m=body, gate_m=1.0)
    assert measured.body_source == "measured" and measured.arm_scale == pytest.approx(0.497 / 0.575)
    assert measured.streamed_arm_scale == pytest.approx(0.497 / 0.575 * 1.1) and len(measured.touches) == 5
    # the person's correction: the measures' moved towards the stance's, less far than without measures
    shift = np.array(profile_from_body(armvec, "p3", body).value_m)
    moved = (np.array(measured.value_m) - shift) / (np.array(measured.touched_m) - shift)
    stance = armvec.model.shoulder_std.numpy()
    assert np.allclose(moved, stance_weight(MEASURED_PERSON_SD_M, stance, 5), atol=1e-5)
    unmeasured = np.array(plain.value_m) / np.array(plain.touched_m)
    assert np.allclose(unmeasured, stance_weight(PERSON_SD_M, stance, 5), atol=1e-5)
    assert moved[0] == pytest.approx(unmeasured[0]) and np.all(moved[1:] < unmeasured[1:])  # height, reach: measured
    del armvec.metrics["touch_slope"]  # a checkpoint made before the slope was recorded
    older = fit_profile(predictor, armvec, "p3", touches, 60.0, gate_m=1.0, fit_body=True)
    assert older.body_source is None and older.arm_scale == 1.0 and older.touch_slope is None
    assert older.streamed_arm_scale == 1.0
    assert np.allclose(older.touched_m, _touch_offsets(predictor, touches, 1.0).mean(axis=0), atol=1e-6)


def test_a_hand_overs_correction_is_saved_with_the_scale_it_was_measured_at(armvec: Checkpoint) -> None:
    from imureach.calibration.apply import profile_from_body, with_value

    touched = fit_profile(StreamingPredictor(armvec, PredictorConfig(onset="none")), armvec, "p2", _touches("p2", 3),
                          60.0, gate_m=1.0)  # offset space, the stance of its touches recorded
    measured = profile_from_body(armvec, "p2", (1.88, 0.335, 0.303))
    assert measured.touch_slope is None and measured.streamed_arm_scale == pytest.approx(measured.arm_scale)
    for profile in (touched, measured):
        # hand-overs set the shoulder with the arm vector at the measures' scale x the slope
        saved = with_value(profile, [0.0, -0.3, 0.2], 1, 0, "shoulder", arm_scale=1.1 * profile.arm_scale)
        assert saved.space == "shoulder" and saved.touched_m is None and saved.contacts == 1
        assert saved.streamed_arm_scale == pytest.approx(1.1 * profile.arm_scale)
    # the same space, no scale given: the profile's stance and slope stay
    same = with_value(touched, [0.01, 0.0, 0.0], 1, 0)
    assert same.touched_m == touched.touched_m and same.touch_slope == touched.touch_slope


def test_a_profile_without_body_source_reads_as_none_and_a_bad_one_is_refused(tmp_path: Path) -> None:
    import json

    from imureach.calibration.profile import ProfileError

    path = tmp_path / "old.json"
    base = {"schema": "imureach.profile/1", "participant": "p2", "model_hash": "h", "wrist_kind": "armvec",
            "space": "offset", "value_m": None}
    path.write_text(json.dumps(base))
    old = read_profile(path)
    assert old.body_source is None and old.touch_slope is None and old.touched_m is None
    assert old.streamed_arm_scale == 1.0  # an earlier version's touches: read as they were made
    path.write_text(json.dumps({**base, "schema": "imureach.profile/2", "touch_slope": 3.0}))
    with pytest.raises(ProfileError, match="touch_slope must be 0.5 to 2 .the model's touch slope. or null, got 3.0"):
        read_profile(path)
    path.write_text(json.dumps({**base, "body_source": "guessed"}))
    with pytest.raises(ProfileError, match="body_source must be one of measured, touches or null, got 'guessed'"):
        read_profile(path)


@pytest.mark.parametrize("slope_after_contact", [True, False])
def test_from_the_first_hand_over_the_arm_vector_takes_the_slope_too(armvec: Checkpoint,
                                                                    slope_after_contact: bool) -> None:
    from imureach.calibration.apply import OnlineCorrection, profile_from_body
    from imureach.calibration.fit import held_estimate
    from imureach.calibration.online import OnlineConfig

    predictor = StreamingPredictor(armvec, PredictorConfig(onset="none"))
    profile = profile_from_body(armvec, "p2", (1.88, 0.335, 0.303), space="shoulder")
    # (a wide gate: the tiny model's shoulder is far from anyone's)
    config = OnlineConfig(gate_m=1.0, slope_after_contact=slope_after_contact)
    correction = OnlineCorrection(predictor, armvec, profile, config)
    assert predictor.arm_scale == pytest.approx(profile.arm_scale)  # the measures' scale until a hand-over
    reaches = study_reaches("p2", 2, 2000, "handover")
    hold = reaches.imu[0][-9:]
    wrist = reaches.wrist[0][-1]
    far = correction.learn(wrist + [0.0, 0.0, 2.0], hold)  # not the person: nothing changes
    assert not far.accepted and predictor.arm_scale == pytest.approx(profile.arm_scale)
    update = correction.learn(wrist, hold)
    scale = profile.arm_scale * (1.1 if slope_after_contact else 1.0)
    assert update.accepted and predictor.arm_scale == pytest.approx(scale)
    # the shoulder it sets is where the hand-over puts it with the arm vector at that scale
    arm = held_estimate(predictor, "shoulder", hold, 60.0)
    assert np.allclose(predictor.shoulder_m, wrist - arm, atol=1e-5)
