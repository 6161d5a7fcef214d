"""The armvec model with torso inputs: its features, its two-band path where the torso is absent,
batch equal to streaming (torso present, dropping out mid-reach, and a two-band stream), export,
and the dataset it needs."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
import pytest
import torch

from imureach.cli import main
from imureach.data.dataset import Dataset, write_dataset
from imureach.errors import InputError
from imureach.models.armvec import ArmVecModelConfig
from imureach.models.armvec.torso import torso_features
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.models.export import export_onnx
from imureach.models.inference import predict_separated, wrist_inputs
from imureach.models.registry import predict
from imureach.sim.config import TorsoConfig
from imureach.sim.simulator import simulate_dataset
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.train.armvec import TorsoAugment, train_armvec
from imureach.train.curriculum import CurriculumConfig
from imureach.train.data import episode_arrays
from imureach.train.wrist import WristTrainConfig
from tests.conftest import small_config

TORSO = ArmVecModelConfig(hidden_sizes=(16,), shoulder_hidden_sizes=(16,), torso_inputs=True)
TRAIN = WristTrainConfig(epochs=2, curriculum=CurriculumConfig(enabled=False))
REPLAY = PredictorConfig(onset="none")
DROPPED = slice(40, 61)  # frames of a test reach whose torso block drops out


@pytest.fixture(scope="module")
def torso_dataset() -> Dataset:
    """The small campaign (84 / 42 reaches) with the sternum band."""
    return simulate_dataset(small_config(torso=TorsoConfig(enabled=True)))


@pytest.fixture(scope="module")
def torso_model(torso_dataset: Dataset, tmp_path_factory: pytest.TempPathFactory) -> Checkpoint:
    """A tiny torso model, saved, exported and loaded back."""
    checkpoint = train_armvec(torso_dataset, TORSO, TRAIN, progress=False)
    folder = save_checkpoint(checkpoint, tmp_path_factory.mktemp("torso") / "armvec")
    export_onnx(load_checkpoint(folder))
    return load_checkpoint(folder)


def test_the_torso_inputs_are_its_readings_and_a_flag_zero_where_absent() -> None:
    reading = np.arange(1.0, 10.0, dtype=np.float32)
    torso = np.stack([reading, np.where(np.arange(9) == 4, np.nan, reading), np.full(9, np.inf)])
    features = torso_features(torso, (3,))
    np.testing.assert_array_equal(features[0], [*reading, 1.0])
    np.testing.assert_array_equal(features[1:], np.zeros((2, 10)))  # NaN or infinity anywhere: absent
    np.testing.assert_array_equal(torso_features(None, (2, 5)), np.zeros((2, 5, 10)))


def test_a_torso_model_s_shoulder_head_reads_the_torso_and_ignores_absent_features(
        torso_model: Checkpoint, torso_dataset: Dataset) -> None:
    test = episode_arrays(torso_dataset, "test")
    width = TORSO.torso_width
    assert torso_model.kind == "armvec" and torso_model.model.input_mean.numel() == 18 + width
    with_torso, arm = predict_separated(torso_model, test.imu[:3], torso=test.torso[:3])
    without, arm_without = predict_separated(torso_model, test.imu[:3])
    assert np.abs(with_torso - without).max() > 1e-3  # the torso moves the shoulder estimate
    np.testing.assert_array_equal(arm, arm_without)  # and not the arm vector: what the arm's bands see
    # absent (flag 0): whatever the features hold, the two-band path
    inputs = wrist_inputs(torso_model, test.imu[:3], torso=None)
    garbage = inputs.clone()
    garbage[:, -width:-1] = float("nan")
    with torch.no_grad():
        np.testing.assert_array_equal(torso_model.model.predict(garbage).numpy(), without.reshape(-1, 3))


def test_the_arm_vector_network_trains_as_without_torso_inputs(torso_model: Checkpoint,
                                                               torso_dataset: Dataset) -> None:
    plain = train_armvec(torso_dataset, dataclasses.replace(TORSO, torso_inputs=False), TRAIN, progress=False)
    test = episode_arrays(torso_dataset, "test")
    _, arm = predict_separated(torso_model, test.imu[:3], torso=test.torso[:3])
    _, plain_arm = predict_separated(plain, test.imu[:3])
    np.testing.assert_allclose(arm, plain_arm, atol=1e-6)  # the same network from the same seed


def _stream(predictor: StreamingPredictor, imu: np.ndarray, torso: np.ndarray | None):
    predictor.reset()
    return [predictor.step(ImuSample(values=v, received_s=float(t), torso=None if torso is None else torso[t]))
            for t, v in enumerate(imu)]


@pytest.mark.parametrize("runtime", ["torch", "onnx"])
def test_streaming_equals_batch_with_the_torso_and_while_it_drops_out(torso_model: Checkpoint,
                                                                      torso_dataset: Dataset, runtime: str) -> None:
    test = episode_arrays(torso_dataset, "test")
    imu, torso = test.imu[:1], test.torso[:1].copy()
    predictor = StreamingPredictor(torso_model, dataclasses.replace(REPLAY, runtime=runtime))
    whole = _stream(predictor, imu[0], torso[0])
    np.testing.assert_allclose([p.wrist_m for p in whole], predict(torso_model, imu, torso=torso)[0], atol=1e-5)
    assert not any("no_torso" in p.flags for p in whole) and predictor.counters["torso_gaps"] == 0

    torso[0, DROPPED] = np.nan
    dropping = _stream(predictor, imu[0], torso[0])
    batch = predict(torso_model, imu, torso=torso)[0]
    np.testing.assert_allclose([p.wrist_m for p in dropping], batch, atol=1e-5)
    two_band = predict(torso_model, imu)[0]
    np.testing.assert_allclose(batch[DROPPED], two_band[DROPPED], atol=1e-6)  # the two-band path there
    flagged = [t for t, p in enumerate(dropping) if "no_torso" in p.flags]
    assert flagged == list(range(DROPPED.start, DROPPED.stop))
    assert predictor.counters["torso_gaps"] == 1 and predictor.counters["no_torso_samples"] == 21


def test_a_two_band_stream_runs_the_two_band_path_and_says_so_once(
        torso_model: Checkpoint, torso_dataset: Dataset, caplog: pytest.LogCaptureFixture) -> None:
    imu = episode_arrays(torso_dataset, "test").imu[:2]
    predictor = StreamingPredictor(torso_model, REPLAY)
    with caplog.at_level(logging.WARNING, logger="imureach.stream.predictor"):
        streamed = [_stream(predictor, episode, None) for episode in imu]
    np.testing.assert_allclose([[p.wrist_m for p in e] for e in streamed], predict(torso_model, imu), atol=1e-5)
    assert all("no_torso" in p.flags for e in streamed for p in e)
    assert predictor.counters["no_torso_samples"] == 240 and predictor.counters["torso_gaps"] == 1
    assert [r.getMessage() for r in caplog.records] == [
        "the wrist model reads the torso band, but this stream has none: predicting on its two-band path "
        "(counted in no_torso_samples)"]


def test_a_model_without_torso_inputs_ignores_the_torso(tiny_armvec: Checkpoint, torso_dataset: Dataset) -> None:
    test = episode_arrays(torso_dataset, "test")
    np.testing.assert_array_equal(predict(tiny_armvec, test.imu[:2], torso=test.torso[:2]),
                                  predict(tiny_armvec, test.imu[:2]))
    predictor = StreamingPredictor(tiny_armvec, REPLAY)
    steps = _stream(predictor, test.imu[0], None)
    assert "no_torso" not in steps[0].flags and predictor.counters["no_torso_samples"] == 0


def test_evaluation_passes_each_episode_s_torso(torso_model: Checkpoint, torso_dataset: Dataset) -> None:
    from imureach.eval.evaluate import evaluate_checkpoint
    from imureach.eval.metrics import errors_mm

    result = evaluate_checkpoint(torso_model, torso_dataset)
    test = episode_arrays(torso_dataset, "test")
    own, arm = predict_separated(torso_model, test.imu, torso=test.torso)
    assert result.name == "armvec[all+torso]"
    assert result.summary.mean_mm == pytest.approx(float(errors_mm(own, test.wrist).mean()), rel=1e-6)


def test_torso_augmentation_turns_the_band_and_drops_a_share_of_samples() -> None:
    samples = torch.ones(10000, 28)
    augmented = TorsoAugment(0.2, mount_deg=4.0)(samples, torch.Generator().manual_seed(0))
    gone = augmented[:, -1] == 0
    assert 0.18 < float(gone.float().mean()) < 0.22
    assert bool((augmented[gone, -10:] == 0).all()) and bool((augmented[:, :-10] == 1).all())
    kept = augmented[~gone]
    assert bool((kept[:, -1] == 1).all())
    vectors = kept[:, -10:-1].reshape(-1, 3, 3)  # gyroscope, accelerometer, magnetometer, each turned
    torch.testing.assert_close(torch.linalg.vector_norm(vectors, dim=-1), torch.full(vectors.shape[:2], 3**0.5))
    turned_deg = torch.rad2deg(torch.arccos((vectors.sum(dim=-1) / 3).clamp(max=1.0)))  # from (1, 1, 1)
    assert 2.0 < float(turned_deg.median()) < 8.0
    torch.testing.assert_close(vectors[:, 0], vectors[:, 2])  # one rotation per sample for all three
    plain = TorsoAugment(0.2)(samples, torch.Generator().manual_seed(0))
    assert bool((plain[plain[:, -1] == 1] == 1).all())  # no mounting: dropped, never turned


def test_a_two_band_dataset_is_refused_for_torso_inputs(written_dataset: Dataset) -> None:
    message = ("torso inputs need a dataset recorded with the torso band; this one has only the arm's two bands; "
               "simulate or record it with the torso band (`imureach simulate --torso`), or drop --torso-inputs")
    with pytest.raises(InputError) as error:
        train_armvec(written_dataset, TORSO, TRAIN, progress=False)
    assert str(error.value) == message


def test_bad_torso_settings_are_refused() -> None:
    with pytest.raises(InputError, match=r"^armvec model: torso_mount_deg must be 0 to 30 deg, got -1"):
        ArmVecModelConfig(torso_inputs=True, torso_mount_deg=-1)
    with pytest.raises(InputError, match=r"^armvec model: torso_dropout must be in \[0, 1\), got 1.0"):
        ArmVecModelConfig(torso_dropout=1.0)
    with pytest.raises(InputError, match=r"^armvec model: torso inputs are read by the shoulder head; give it "):
        ArmVecModelConfig(torso_inputs=True, shoulder_hidden_sizes=())
    assert ArmVecModelConfig().torso_width == 0 and TORSO.torso_width == 10


def test_train_wrist_torso_inputs_from_the_command_line(torso_dataset: Dataset, small_dataset_dir: Path,
                                                        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    data = tmp_path / "torso"
    write_dataset(torso_dataset, data)
    common = ["--hidden", "8", "--epochs", "1", "--no-curriculum", "--quiet", "--torso-inputs"]
    assert main(["train", "wrist", "--kind", "armvec", "--data", str(data), "--out", str(tmp_path / "m"),
                 *common, "--mount-augment"]) == 0
    assert load_checkpoint(tmp_path / "m").model.config.torso_inputs
    capsys.readouterr()
    assert main(["train", "wrist", "--kind", "armvec", "--data", str(small_dataset_dir),
                 "--out", str(tmp_path / "n"), *common]) == 2
    assert "drop --torso-inputs" in capsys.readouterr().err
    assert main(["train", "wrist", "--data", str(data), "--out", str(tmp_path / "o"), *common]) == 2
    assert "--torso-inputs is for an armvec model: add --kind armvec" in capsys.readouterr().err


def test_a_target_model_on_a_torso_wrist_model_trains_on_and_streams_with_the_torso(torso_model: Checkpoint,
                                                                                   torso_dataset: Dataset) -> None:
    from imureach.models.inference import predict_targets, predict_wrist
    from imureach.train.target import train_target
    from tests.trained_models import TINY_TARGET, TINY_TARGET_TRAIN

    target = train_target(torso_dataset, torso_model, TINY_TARGET, TINY_TARGET_TRAIN, progress=False)
    from imureach.train.data import split_by_session

    train, _ = split_by_session(episode_arrays(torso_dataset, "train"), TINY_TARGET_TRAIN.val_sessions)
    test = episode_arrays(torso_dataset, "test")
    # its training inputs were the wrist model's estimates with the torso
    with_torso_mm = 1000 * np.linalg.norm(predict_wrist(torso_model, train.imu, train.body_m, torso=train.torso)
                                          - train.wrist, axis=-1).mean()
    assert target.metrics["wrist_inputs"]["train_mm"] == pytest.approx(with_torso_mm, abs=1e-3)
    expected = predict(target, test.imu[:1], torso=test.torso[:1])
    two_band = predict_targets(target, test.imu[:1])
    window = TINY_TARGET.window
    assert not np.allclose(expected[0, window - 1:], two_band[0, window - 1:])  # the torso reaches the target
    predictor = StreamingPredictor(target, REPLAY)
    steps = _stream(predictor, test.imu[0], test.torso[0])
    np.testing.assert_allclose([p.target_m for p in steps[window - 1:]], expected[0, window - 1:], atol=1e-6)
    assert predictor.counters["no_torso_samples"] == 0 and not any("no_torso" in p.flags for p in steps)


def test_a_hand_over_is_learnt_with_the_torso_where_the_model_reads_it(torso_model: Checkpoint,
                                                                       torso_dataset: Dataset) -> None:
    from imureach.calibration.fit import HOLD_S, held_estimate

    predictor = StreamingPredictor(torso_model, REPLAY)
    test = episode_arrays(torso_dataset, "test")
    values, torso = test.imu[0], test.torso[0]
    count = round(HOLD_S * 60.0)
    with_torso = held_estimate(predictor, "shoulder", values, 60.0, torso=torso)
    expected = np.mean([predictor.wrist_estimate(v, np.zeros(3), torso=t)
                        for v, t in zip(values[-count:], torso[-count:])], axis=0)
    np.testing.assert_allclose(with_torso, expected, atol=1e-7)
    # the arm vector (space "shoulder") is the same network with or without the torso: the offset's
    # estimate, the model's own shoulder, is where the torso shows
    assert not np.allclose(held_estimate(predictor, "offset", values, 60.0, torso=torso),
                           held_estimate(predictor, "offset", values, 60.0))


def test_calibration_touches_are_estimated_with_the_torso_where_the_model_reads_it(
        torso_model: Checkpoint, torso_dataset: Dataset, tmp_path: Path) -> None:
    from imureach.calibration.apply import fit_profile
    from imureach.calibration.fit import held_estimate, touch_label
    from imureach.data.schema import IMU_CHANNELS, TORSO_CHANNELS
    from imureach.record.calibrate import touches_from_dataset

    folder = tmp_path / "three-band"
    write_dataset(torso_dataset, folder)
    touches = touches_from_dataset(folder, torso_dataset.meta.participants[0].name, 3)
    np.testing.assert_array_equal(touches[0].imu, torso_dataset.frames(IMU_CHANNELS)[0])
    np.testing.assert_array_equal(touches[0].torso, torso_dataset.frames(TORSO_CHANNELS)[0])
    predictor = StreamingPredictor(torso_model, REPLAY)
    board = torso_dataset.meta.board
    profile = fit_profile(predictor, torso_model, "p1", [(t.cell, t.imu, t.torso) for t in touches], 60.0, board)
    expected = [touch_label(board, t.cell, 0.045) - held_estimate(predictor, "offset", t.imu, 60.0, torso=t.torso)
                for t in touches]
    np.testing.assert_allclose([touch.implied_m for touch in profile.touches], expected, atol=1e-6)
    two_band = fit_profile(predictor, torso_model, "p1", [(t.cell, t.imu) for t in touches], 60.0, board)
    assert not np.allclose(profile.value_m, two_band.value_m)  # the torso is read, not dropped


# the trunk's lean (imureach.models.armvec.lean)

LEAN = dataclasses.replace(TORSO, trunk_lean=True)


@pytest.fixture(scope="module")
def lean_model(torso_dataset: Dataset, tmp_path_factory: pytest.TempPathFactory) -> Checkpoint:
    """A tiny torso model with the trunk's lean, saved and loaded back."""
    checkpoint = train_armvec(torso_dataset, LEAN, TRAIN, progress=False)
    return load_checkpoint(save_checkpoint(checkpoint, tmp_path_factory.mktemp("lean") / "armvec"))


def test_the_lean_fit_recovers_a_linear_relation_and_measures_from_each_episode_start() -> None:
    from imureach.models.armvec.lean import N_FEATURES, fit_lean, lean_features

    rng = np.random.default_rng(3)
    torso = rng.normal(0.0, 1.0, (40, 30, 9)) + np.array([0, 0, 0, 0, 0, 9.8, 20, 0, -30])
    truth = rng.normal(0.0, 0.01, (N_FEATURES, 3))
    shoulder = lean_features(torso, torso[:, :1]) @ truth + rng.normal(0, 0.3, (40, 1, 3))  # + each episode's place
    fit = fit_lean(torso, shoulder, ridge=1e-9)
    lean = shoulder - shoulder[:, :1]
    np.testing.assert_allclose(fit.predict(torso, torso[:, :1]), lean, atol=1e-6)
    with pytest.raises(InputError, match=r"need \(E, T, 9\) readings and \(E, T, 3\) shoulder positions"):
        fit_lean(torso[0], shoulder[0])


def test_a_lean_model_round_trips_and_older_torso_models_have_none(lean_model: Checkpoint,
                                                                   torso_model: Checkpoint) -> None:
    fit = lean_model.model.lean()
    assert fit is not None and np.abs(fit.weights).max() > 0
    report = lean_model.metrics["trunk_lean"]
    assert report["val_end_mm"] < report["val_end_without_mm"]  # it explains some of the lean on held-out sessions
    assert torso_model.model.lean() is None and "trunk_lean" not in torso_model.metrics
    from imureach.robot.study import StudyConfig, make_predictor

    assert make_predictor(lean_model, StudyConfig(shoulder="known"))._lean is not None
    for config in (StudyConfig(shoulder="tracked"), StudyConfig(trunk_lean=False)):  # tracked has its lean already
        assert make_predictor(lean_model, config)._lean is None
    with pytest.raises(InputError, match="the trunk's lean is estimated from the torso band; set torso_inputs"):
        ArmVecModelConfig(trunk_lean=True)


def test_a_given_shoulder_moves_with_the_lean_since_the_reach_began(lean_model: Checkpoint,
                                                                    torso_dataset: Dataset) -> None:
    test = episode_arrays(torso_dataset, "test")
    imu, torso = test.imu[0], test.torso[0]
    given = np.array([0.05, -0.45, 0.30], np.float32)
    _, arm = predict_separated(lean_model, imu[None], torso=torso[None])
    lean = lean_model.model.lean().predict(torso, torso[0])
    assert np.abs(lean).max() > 0.002  # the test can tell

    def streamed(config: PredictorConfig, sternum=torso) -> np.ndarray:
        predictor = StreamingPredictor(lean_model, config)
        return np.array([predictor.step(ImuSample(values=v, received_s=k / 60.0, seq=k, torso=t)).wrist_m
                         for k, (v, t) in enumerate(zip(imu, sternum))])

    with_lean = streamed(dataclasses.replace(REPLAY, shoulder_m=tuple(given)))
    np.testing.assert_allclose(with_lean, given + lean + arm[0], atol=2e-5)
    without = streamed(dataclasses.replace(REPLAY, shoulder_m=tuple(given), trunk_lean=False))
    np.testing.assert_allclose(without, given + arm[0], atol=2e-5)
    own, _ = predict_separated(lean_model, imu[None], torso=torso[None])
    np.testing.assert_allclose(streamed(REPLAY), own[0], atol=2e-5)  # the model's own shoulder: no lean added
    # where the torso drops out the given shoulder holds (no reading, no lean), and the lean resumes after
    dropped = torso.copy()
    dropped[DROPPED] = np.nan
    gap = streamed(dataclasses.replace(REPLAY, shoulder_m=tuple(given)), dropped)
    np.testing.assert_allclose(gap[DROPPED], given + arm[0][DROPPED], atol=2e-5)
    after = slice(DROPPED.stop, None)
    np.testing.assert_allclose(gap[after], with_lean[after], atol=2e-5)
    # one estimate measures the lean from the start it is given
    predictor = StreamingPredictor(lean_model, REPLAY)
    single = predictor.wrist_estimate(imu[-1], np.zeros(3), torso=torso[-1], start=torso[0])
    np.testing.assert_allclose(single, lean[-1] + arm[0][-1], atol=2e-5)


@pytest.mark.parametrize("model", ["lean_model", "torso_model"])  # with a lean estimator, and without one
def test_under_onset_detection_the_lean_is_measured_from_the_rest_and_held_while_moving(
        model: str, torso_dataset: Dataset, request: pytest.FixtureRequest) -> None:
    test = episode_arrays(torso_dataset, "test")
    checkpoint = request.getfixturevalue(model)
    predictor = StreamingPredictor(checkpoint, PredictorConfig(onset="detect", shoulder_m=(0.0, -0.45, 0.3)))
    assert predictor.rest_torso is None and predictor.reach == -1
    starts, moving = [], []
    for k, (values, torso) in enumerate(zip(test.imu[0], test.torso[0])):
        predictor.step(ImuSample(values=values, received_s=k / 60.0, seq=k, torso=torso))
        starts.append(predictor.rest_torso)  # the reading self-calibration compares stances by
        moving.append(predictor._detector.moving)
    np.testing.assert_array_equal(starts[0], test.torso[0, 0])
    assert predictor.reach == 0
    starts, moving = np.array(starts), np.array(moving)
    assert moving.any() and not moving[0]
    held = np.flatnonzero(moving[:-1]) + 1  # each sample after one where the arm moved
    np.testing.assert_array_equal(starts[held], starts[held - 1])
    still = np.flatnonzero(~moving[:-1]) + 1
    assert not np.array_equal(starts[still], starts[still - 1])  # at rest it follows the readings


def test_a_touch_implies_the_shoulder_before_the_reach(lean_model: Checkpoint, torso_dataset: Dataset) -> None:
    from imureach.calibration.fit import HOLD_S, implied_correction

    test = episode_arrays(torso_dataset, "test")
    imu, torso = test.imu[0], test.torso[0]
    predictor = StreamingPredictor(lean_model, REPLAY)
    label = np.array([0.1, -0.05, 0.4])
    implied = implied_correction(predictor, "shoulder", imu, label, 60.0, torso=torso)
    count = round(HOLD_S * 60.0)
    _, arm = predict_separated(lean_model, imu[None], torso=torso[None])
    lean = lean_model.model.lean().predict(torso, torso[0])
    np.testing.assert_allclose(implied, label - (arm[0][-count:] + lean[-count:]).mean(axis=0), atol=2e-5)


def test_the_sternum_strap_is_turned_in_training_where_the_arm_bands_mounts_are_fitted() -> None:
    """In the mount's frames the arm bands' mounts are fitted, not augmented; the strap's is not
    fitted, so the shoulder head still trains on it turned."""
    from imureach.train.armvec import shoulder_task
    from imureach.train.augment import MountAugmentConfig
    from imureach.train.wrist import WristTrainConfig

    plain = WristTrainConfig(mount_augment=MountAugmentConfig(enabled=False))
    for config, turned in ((ArmVecModelConfig(torso_inputs=True, mount_frame=True), 4.0),
                           (ArmVecModelConfig(torso_inputs=True), 0.0)):
        assert shoulder_task(config, plain).keywords["torso"].mount.axial_std_deg == turned
