"""The target model's wrist inputs out of fold: folds of sessions, estimates from models that never
saw their session, in-sample training unchanged, and (the simulator as the oracle) out-of-fold
estimates as poor on training episodes as a new donning's."""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import pytest
import torch

from imureach.data.dataset import Dataset
from imureach.errors import InputError
from imureach.models.armvec import ArmVecModelConfig
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.models.inference import predict_wrist
from imureach.models.wrist import WristModelConfig
from imureach.sim.config import ProtocolConfig, SimulatorConfig
from imureach.sim.simulator import simulate_dataset
from imureach.train import oof
from imureach.train import target as train_target_module
from imureach.train.armvec import train_armvec
from imureach.train.data import EpisodeArrays, episode_arrays, split_by_session
from imureach.train.target import TargetTrainConfig, train_target
from imureach.train.wrist import WristTrainConfig, train_wrist
from tests.trained_models import DIRECT, TINY_TARGET, TINY_TARGET_TRAIN, TINY_WRIST, TINY_WRIST_TRAIN

# 84 training reaches in 4 sessions (3 to train on, 1 to validate), 42 test reaches
FOUR_SESSIONS = ProtocolConfig(train_per_cell=2, test_per_cell=1, train_sessions=4, test_sessions=1)


@pytest.fixture(scope="module")
def four_sessions() -> Dataset:
    return simulate_dataset(SimulatorConfig(seed=7, protocol=FOUR_SESSIONS))


@pytest.fixture(scope="module")
def small_wrist(four_sessions: Dataset) -> Checkpoint:
    return train_wrist(four_sessions, TINY_WRIST, TINY_WRIST_TRAIN, progress=False)


def weights_digest(model: torch.nn.Module) -> str:
    digest = hashlib.sha256()
    for name, tensor in sorted(model.state_dict().items()):
        digest.update(name.encode())
        digest.update(tensor.detach().contiguous().numpy().tobytes())
    return digest.hexdigest()


def test_in_sample_inputs_are_the_wrist_models_own_estimates(four_sessions: Dataset, small_wrist: Checkpoint) -> None:
    # the paper's inputs, as before out-of-fold estimates existed: the wrist model's estimates of the
    # very episodes it trained on, nothing retrained (a pinned weights digest would hold only on one
    # CPU's floating-point kernels; the same inputs and seed give the same weights on any one machine)
    assert TINY_TARGET_TRAIN.oof_folds == 0  # in-sample is the default, as the paper trains
    train, val = split_by_session(episode_arrays(four_sessions, "train"), TINY_TARGET_TRAIN.val_sessions)
    made, _ = train_target_module.wrist_estimates(four_sessions, small_wrist, TINY_TARGET, TINY_TARGET_TRAIN,
                                                  train, val, progress=False)
    np.testing.assert_array_equal(made[0], predict_wrist(small_wrist, train.imu, train.body_m))
    np.testing.assert_array_equal(made[1], predict_wrist(small_wrist, val.imu, val.body_m))
    target = train_target(four_sessions, small_wrist, TINY_TARGET, TINY_TARGET_TRAIN, progress=False)
    again = train_target(four_sessions, small_wrist, TINY_TARGET, TINY_TARGET_TRAIN, progress=False)
    assert weights_digest(target.model) == weights_digest(again.model)
    inputs = target.metrics["wrist_inputs"]
    assert inputs["mode"] == "in_sample"
    assert inputs["train_mm"] == pytest.approx(oof.error_mm(predict_wrist(small_wrist, train.imu), train.wrist))


def test_every_training_episode_is_estimated_once_by_a_model_that_never_saw_its_session(
        four_sessions: Dataset, small_wrist: Checkpoint, monkeypatch: pytest.MonkeyPatch) -> None:
    trained: list[tuple[Checkpoint, set[int]]] = []  # each fold model and the sessions it was given

    def recording(wrist, dataset, val_sessions, progress):
        model = retrain(wrist, dataset, val_sessions, progress)
        trained.append((model, set(episode_arrays(dataset, "train").session.tolist())))
        return model

    retrain = oof.retrain_wrist
    monkeypatch.setattr(oof, "retrain_wrist", recording)
    train, val = split_by_session(episode_arrays(four_sessions, "train"), 1)
    folds = oof.fold_estimates(four_sessions, small_wrist, train, val, 3, 1, progress=False)
    assert len(trained) == 3
    given = [sessions - set(val.session.tolist()) for _, sessions in trained]  # what each fold model trained on
    matches = np.stack([np.all(predict_wrist(model, train.imu, train.body_m) == folds.train, axis=(1, 2))
                        for model, _ in trained], axis=1)  # (E, folds): whose estimate each episode has
    assert (matches.sum(axis=1) == 1).all()
    for episode, model in enumerate(matches.argmax(axis=1)):
        assert train.session[episode] not in given[model]
    held_out = [set(fold["sessions"]) for fold in folds.report["folds"]]
    assert set().union(*held_out) == set(train.session.tolist()) and sum(map(len, held_out)) == 3
    assert [set(fold["train_sessions"]) for fold in folds.report["folds"]] == given
    assert all(fold["val_sessions"] == [int(val.session[0])] for fold in folds.report["folds"])


def test_folds_deal_each_participants_sessions_apart_and_refuse_a_body_with_one_session() -> None:
    people = np.array(["p1"] * 4 + ["p2"] * 3)
    sessions = np.array([0, 0, 1, 2, 5, 6, 6])
    fold = oof.deal_folds(_episodes(people, sessions), 2)
    assert fold.tolist() == [0, 0, 1, 0, 1, 0, 0]  # p1's sessions 0, 1, 2, then p2's 5, 6
    with pytest.raises(InputError, match=r"2 training sessions of each participant .* p2 have 1"):
        oof.deal_folds(_episodes(np.array(["p1", "p1", "p2"]), np.array([0, 1, 2])), 2)
    with pytest.raises(InputError, match=r"4 folds need at least 4 training sessions .* there are 3"):
        oof.deal_folds(_episodes(np.array(["p1"] * 3), np.array([0, 1, 2])), 4)


def _episodes(participant: np.ndarray, session: np.ndarray) -> EpisodeArrays:
    n = len(session)
    return EpisodeArrays(imu=np.zeros((n, 2, 18), np.float32), wrist=np.zeros((n, 2, 3), np.float32),
                         session=session, participant=participant, target_cell=np.array(["a"] * n),
                         episode_index=np.arange(n), body_m=np.zeros((n, 3), np.float32))


def test_out_of_fold_estimates_of_training_episodes_are_far_worse_than_in_sample_ones(four_sessions: Dataset,
                                                                                     tmp_path: Path) -> None:
    # a wrist model large and long-trained enough to learn its training sessions' donnings
    wrist = train_wrist(four_sessions, WristModelConfig(hidden_sizes=(64, 64)),
                        WristTrainConfig(epochs=15, curriculum=DIRECT), progress=False)
    config = dataclasses.replace(TINY_TARGET_TRAIN, epochs=1, oof_folds=3)
    target = train_target(four_sessions, wrist, TINY_TARGET, config, progress=False)
    inputs = target.metrics["wrist_inputs"]
    assert inputs["mode"] == "out_of_fold" and len(inputs["folds"]) == 3
    assert inputs["train_mm"] > 1.8 * inputs["in_sample_train_mm"]
    # as poor as a session no model trained on: the validation session's
    assert inputs["train_mm"] == pytest.approx(inputs["val_mm"], rel=0.3)
    assert target.wrist is wrist  # what runs at test time: the model trained on every session
    assert load_checkpoint(save_checkpoint(target, tmp_path / "target")).metrics["wrist_inputs"] == inputs


def test_an_armvec_wrist_model_is_retrained_as_itself(four_sessions: Dataset) -> None:
    config = ArmVecModelConfig(hidden_sizes=(16,), shoulder_hidden_sizes=(16,))
    armvec = train_armvec(four_sessions, config, dataclasses.replace(TINY_WRIST_TRAIN, epochs=1), progress=False)
    fold = oof.retrain_wrist(armvec, oof.training_sessions(four_sessions, [0, 1, 3]), 1, progress=False)
    assert fold.kind == "armvec" and fold.model.config == config
    assert fold.train_config == armvec.train_config
    assert fold.metrics["validation_sessions"] == [3]


def test_a_wrist_model_of_another_kind_is_refused(small_wrist: Checkpoint, four_sessions: Dataset) -> None:
    other = dataclasses.replace(small_wrist, kind="mystery")
    with pytest.raises(InputError, match=r"a 'mystery' wrist model cannot be retrained here \(kinds wrist, armvec\)"):
        oof.retrain_wrist(other, four_sessions, 1, progress=False)


@pytest.mark.parametrize("folds", [1, -1, True, 101])
def test_a_bad_fold_count_is_refused(folds) -> None:
    with pytest.raises(InputError) as error:
        TargetTrainConfig(oof_folds=folds)
    assert str(error.value) == (
        f"training: oof_folds (--oof-folds) is {folds!r}; expected 0 (the wrist model's in-sample estimates, as the "
        "paper trains) or 2 to 100 folds of sessions (out-of-fold estimates, e.g. 5)")
