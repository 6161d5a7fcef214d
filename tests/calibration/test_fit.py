"""Calibration against the simulator's truth: touches of cell centres give the person's offset
from the model; a touch of the wrong cell is left out; a profile meant for another model or
person is refused."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from imureach.calibration.apply import apply_profile, fit_profile
from imureach.calibration.fit import held_estimate, robust_mean
from imureach.calibration.profile import Profile, ProfileError, check_profile, read_profile, write_profile
from imureach.data.schema import IMU_CHANNELS
from imureach.models.checkpoint import Checkpoint, load_checkpoint
from imureach.sim.config import MotionConfig, ProtocolConfig, SimulatorConfig
from imureach.sim.simulator import simulate_dataset
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample

CELLS = ("D2", "A0", "G5", "A5", "G0")


@pytest.fixture(scope="module")
def centre_touches():
    """A reach to every cell's centre (1 mm margin), the wrist 45 mm in front of the board: the
    cell labels are then the truth, and the fit can be held to the simulator's wrist."""
    motion = dataclasses.replace(MotionConfig(), cell_margin_m=0.049, hand_offset_m=(0.045, 0.045))
    config = SimulatorConfig(seed=11, motion=motion,
                             protocol=ProtocolConfig(train_per_cell=0, test_per_cell=1, test_sessions=1))
    dataset = simulate_dataset(config)
    cells = list(dataset.episodes().target_cell)
    pick = [cells.index(c) for c in CELLS]
    imu = dataset.frames(IMU_CHANNELS)[pick]
    final_wrist = dataset.frames(("wrist_x", "wrist_y", "wrist_z"))[pick, -1]
    return [(c, imu[k]) for k, c in enumerate(CELLS)], final_wrist


@pytest.fixture(scope="module")
def wrist_model(saved_wrist_dir: Path) -> Checkpoint:
    return load_checkpoint(saved_wrist_dir)


def _predictor(checkpoint: Checkpoint) -> StreamingPredictor:
    return StreamingPredictor(checkpoint, PredictorConfig(onset="none"))


def test_five_centre_touches_recover_the_persons_offset_within_1_cm(centre_touches, wrist_model) -> None:
    touches, final_wrist = centre_touches
    predictor = _predictor(wrist_model)
    profile = fit_profile(predictor, wrist_model, "p1", touches, 60.0, gate_m=1.0)  # a tiny model scatters widely
    # the truth: where the wrist was, less where the model put it while the hand rested
    truth = np.mean([final_wrist[k] - held_estimate(predictor, "offset", imu, 60.0)
                     for k, (_, imu) in enumerate(touches)], axis=0)
    assert profile.space == "offset" and all(t.used for t in profile.touches)
    assert np.linalg.norm(np.array(profile.value_m) - truth) < 0.010
    # applied, the model's estimate at a touch moves by exactly the correction
    before = held_estimate(predictor, "offset", touches[0][1], 60.0)
    apply_profile(predictor, profile, wrist_model, "p1")
    predictor.reset()
    streamed = [predictor.step(ImuSample(values=v, received_s=k / 60.0)).wrist_m for k, v in enumerate(touches[0][1])]
    assert np.allclose(np.mean(streamed[-9:], axis=0), before + np.array(profile.value_m), atol=1e-5)


def test_a_touch_of_the_wrong_cell_is_left_out(centre_touches, wrist_model) -> None:
    touches, _ = centre_touches
    predictor = _predictor(wrist_model)
    # four touches of D2 that agree (the tiny model's touches scatter too widely to tell a wrong cell apart),
    # then a fifth reach to D2 labelled as a touch of G5, 30 cm away
    same = [touches[0]] * 4
    good = fit_profile(predictor, wrist_model, "p1", same, 60.0)
    wrong = fit_profile(predictor, wrist_model, "p1", same + [("G5", touches[0][1])], 60.0)
    assert [t.used for t in wrong.touches] == [True, True, True, True, False]
    assert np.allclose(wrong.value_m, good.value_m, atol=1e-9)


def test_touches_that_all_disagree_give_no_correction(centre_touches, wrist_model, tiny_armvec) -> None:
    touches, _ = centre_touches
    # one reach to D2, and the same reach labelled as a touch of G5, 30 cm away: neither is within the gate
    both = [touches[0], ("G5", touches[0][1])]
    profile = fit_profile(_predictor(wrist_model), wrist_model, "p1", both, 60.0)
    assert [t.used for t in profile.touches] == [False, False] and profile.value_m is None
    armvec = fit_profile(_predictor(tiny_armvec), tiny_armvec, "p1", both, 60.0)
    assert [t.used for t in armvec.touches] == [False, False] and armvec.value_m == (0.0, 0.0, 0.0)


def test_robust_mean_is_the_mean_within_the_gate_and_the_median_without() -> None:
    points = np.array([[0.0, 0, 0], [0.02, 0, 0], [0.04, 0, 0], [0.5, 0, 0]])
    fit = robust_mean(points, gate_m=0.12)
    assert fit.used.tolist() == [True, True, True, False]
    assert np.allclose(fit.value_m, [0.02, 0, 0])
    far = robust_mean(np.array([[0.0, 0, 0], [0.4, 0, 0]]), gate_m=0.12)
    assert not far.used.any() and np.allclose(far.value_m, [0.2, 0, 0])


def test_the_person_from_touches_in_one_stance_is_the_normal_posterior_mean() -> None:
    from imureach.calibration.fit import person_from_stance, stance_weight

    # people about the prior, a stance about its person, five touches about their stance (per axis, m)
    rng = np.random.default_rng(0)
    person_sd, stance_sd, touch_sd, count = np.array([0.015, 0.046, 0.106]), np.array([0.042, 0.019, 0.041]), 0.025, 5
    person = rng.normal(0.0, person_sd, (100_000, 3))
    touched = (person + rng.normal(0.0, stance_sd, person.shape)
               + rng.normal(0.0, touch_sd, (len(person), count, 3)).mean(axis=1))
    weight = stance_weight(person_sd, stance_sd, count, touch_sd)
    # the weight is the least-squares slope of the person on the touches' mean
    assert np.allclose(weight, (person * touched).sum(axis=0) / (touched**2).sum(axis=0), atol=0.01)
    estimate = person_from_stance(touched, np.zeros(3), weight)
    error = ((estimate - person) ** 2).mean(axis=0)
    assert np.all(error < ((touched - person) ** 2).mean(axis=0)) and np.all(error < (person**2).mean(axis=0))
    # from another prior, the same step towards the touches
    assert np.allclose(person_from_stance([0.1, 0.1, 0.1], [0.05, 0.0, 0.0], weight),
                       np.array([0.05, 0.0, 0.0]) + weight * [0.05, 0.1, 0.1])
    # more touches tell more, but never more than the stance's own scatter allows
    assert np.all(stance_weight(person_sd, stance_sd, 1) < weight)
    assert np.allclose(stance_weight(person_sd, stance_sd, 10**9), person_sd**2 / (person_sd**2 + stance_sd**2))


def test_a_profile_round_trips_and_is_refused_for_another_model_or_person(
        centre_touches, wrist_model, saved_target_dir: Path, tmp_path: Path) -> None:
    profile = fit_profile(_predictor(wrist_model), wrist_model, "p2", centre_touches[0], 60.0)
    path = write_profile(profile, tmp_path / "p2.json")
    again = read_profile(path)
    assert dataclasses.replace(again, updated_unix_s=0) == dataclasses.replace(
        profile, updated_unix_s=0, value_m=again.value_m, touches=again.touches)
    assert np.allclose(again.value_m, profile.value_m, atol=1e-6)
    target = load_checkpoint(saved_target_dir)  # LSTM-Pos on this very wrist model: the same correction applies
    check_profile(again, target, "p2")
    with pytest.raises(ProfileError, match=r"is 'p2''s, not 'p3''s; use their own profile or calibrate them"):
        check_profile(again, wrist_model, "p3")
    other = dataclasses.replace(again, model_hash="sha256:" + "0" * 64)
    with pytest.raises(ProfileError, match=r"was fitted for another wrist model .*; calibrate again with this model"):
        check_profile(other, wrist_model)
    with pytest.raises(ProfileError, match=r"a shoulder correction needs a wrist model that keeps the shoulder "
                                           r"separate \(kind armvec\), not 'wrist'"):
        check_profile(dataclasses.replace(again, space="shoulder"), wrist_model)


@pytest.mark.hostile("profile")
@pytest.mark.parametrize("text, message", [
    ("{", r"not valid JSON"),
    ('{"schema": "imureach.prediction/1"}', r"not a participant profile \(schema 'imureach.prediction/1'"),
    ('{"schema": "imureach.profile/1", "participant": "p2", "model_hash": "h", "wrist_kind": "wrist", '
     '"space": "offset", "value_m": [0, "x", 0]}', r"value_m must be a finite number, got 'x'"),
    ('{"schema": "imureach.profile/1", "participant": "p2", "model_hash": "h", "wrist_kind": "wrist", '
     '"space": "elbow", "value_m": null}', r"profile space must be one of shoulder, offset, got 'elbow'"),
    ('{"schema": "imureach.profile/1", "participant": "", "model_hash": "h", "wrist_kind": "wrist", '
     '"space": "offset", "value_m": null}', r"participant must be a non-empty string"),
])
def test_a_damaged_profile_is_refused_in_one_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "p.json"
    path.write_text(text)
    with pytest.raises(ProfileError, match=message):
        read_profile(path)


def test_a_missing_profile_names_the_command_that_writes_one(tmp_path: Path) -> None:
    with pytest.raises(ProfileError, match=r"no profile there; write one with `imureach calibrate --out "):
        read_profile(tmp_path / "none.json")


def test_profile_values_are_checked() -> None:
    with pytest.raises(ProfileError, match="three finite numbers"):
        Profile("p1", "h", "wrist", "offset", (0.0, float("nan"), 0.0))


def test_a_persons_measures_scale_the_arm_and_move_the_shoulder(tiny_armvec: Checkpoint, tmp_path: Path) -> None:
    from imureach.calibration.apply import SHOULDER_HEIGHT_FRACTION, profile_from_body
    from imureach.models.checkpoint import save_checkpoint

    armvec = load_checkpoint(save_checkpoint(tiny_armvec, tmp_path / "armvec"))
    trained = armvec.metrics["training_body_m"]
    assert trained == pytest.approx([1.75, 0.29, 0.285])  # the small campaign is p1's alone
    profile = profile_from_body(armvec, "p2", (1.88, 0.335, 0.303))
    assert profile.arm_scale == pytest.approx(0.638 / 0.575)
    assert profile.space == "offset"
    assert np.allclose(profile.value_m, [0.0, 0.0, SHOULDER_HEIGHT_FRACTION * 0.13], atol=1e-6)
    same = profile_from_body(armvec, "p1", trained)
    assert same.arm_scale == pytest.approx(1.0) and same.value_m is None


def test_touches_are_read_by_the_mount_the_stream_of_their_donning_holds(tiny_mount_armvec, written_dataset,
                                                                         monkeypatch) -> None:
    """A model in the mount's frames: the touches' samples at rest fit the mount before they are read,
    so the correction is the one a stream of that donning (which has learnt the mount) needs, not the
    nominal mount's."""
    from imureach.train.data import episode_arrays

    test = episode_arrays(written_dataset, "test")
    one = np.flatnonzero(test.donnings == test.donnings[0])[:5]
    touches = [(str(test.target_cell[e]), test.imu[e]) for e in one]
    learnt = _predictor(tiny_mount_armvec)
    profile = fit_profile(learnt, tiny_mount_armvec, "p1", touches, 60.0, gate_m=1.0)
    assert learnt.mount.fitted
    streamed = _predictor(tiny_mount_armvec)  # a stream of the donning first, then the same touches
    for _, imu in touches:
        for k, values in enumerate(imu):
            streamed.step(ImuSample(values=values, received_s=k / 60.0))
        streamed.reset()
    assert streamed.mount.fitted
    after_stream = fit_profile(streamed, tiny_mount_armvec, "p1", touches, 60.0, gate_m=1.0)
    np.testing.assert_allclose(profile.value_m, after_stream.value_m, atol=0.001)
    monkeypatch.setattr(StreamingPredictor, "learn_mount", lambda self, imu: None)  # read by the nominal mount
    nominal = fit_profile(_predictor(tiny_mount_armvec), tiny_mount_armvec, "p1", touches, 60.0, gate_m=1.0)
    assert np.linalg.norm(np.subtract(nominal.value_m, after_stream.value_m)) > 0.003
