"""Training end to end on the small campaign: the models learn, are reproducible and resume exactly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from imureach.data.dataset import Dataset
from imureach.eval.metrics import errors_mm
from imureach.features.normalizer import Normalizer
from imureach.features.sets import select_channels
from imureach.models.baselines import MeanTarget
from imureach.models.checkpoint import Checkpoint
from imureach.models.inference import predict_targets, predict_wrist
from imureach.models.target import TargetModelConfig
from imureach.models.wrist import WristModelConfig
from imureach.train.curriculum import CurriculumConfig
from imureach.train.data import episode_arrays, split_by_session
from imureach.train.target import TargetTrainConfig, train_target
from imureach.train.wrist import WristTrainConfig, train_wrist
from tests.trained_models import (
    DIRECT,
    TINY_TARGET,
    TINY_TARGET_TRAIN,
    TINY_WRIST,
    TINY_WRIST_TRAIN,
)

WRIST = WristModelConfig(hidden_sizes=(64, 64))
WRIST_TRAIN = WristTrainConfig(epochs=8, curriculum=DIRECT)
TARGET = TargetModelConfig(window=60, branches=2, rows=1, hidden_size=16)
TARGET_TRAIN = TargetTrainConfig(epochs=5, curriculum=DIRECT)


def weights(checkpoint: Checkpoint) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in checkpoint.model.state_dict().items()}


def assert_same_weights(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


@pytest.fixture(scope="module")
def wrist_model(small_dataset: Dataset) -> Checkpoint:
    torch.manual_seed(0)
    return train_wrist(small_dataset, WRIST, WRIST_TRAIN, progress=False)


@pytest.fixture(scope="module")
def splits(small_dataset: Dataset):
    return episode_arrays(small_dataset, "train"), episode_arrays(small_dataset, "test")


def test_wrist_model_beats_the_mean_position(wrist_model: Checkpoint, splits) -> None:
    train, test = splits
    model_mm = errors_mm(predict_wrist(wrist_model, test.imu), test.wrist).mean()
    constant = np.broadcast_to(train.wrist.reshape(-1, 3).mean(axis=0), test.wrist.shape)
    mean_mm = errors_mm(constant, test.wrist).mean()
    assert model_mm < 0.6 * mean_mm, (model_mm, mean_mm)
    assert wrist_model.metrics["status"] == "complete"
    assert wrist_model.metrics["val_mm"] == min(h["val_mm"] for h in wrist_model.history)


def test_lstm_pos_beats_the_mean_target(small_dataset: Dataset, wrist_model: Checkpoint, splits) -> None:
    train, test = splits
    torch.manual_seed(0)
    target = train_target(small_dataset, wrist_model, TARGET, TARGET_TRAIN, progress=False)
    predicted = predict_targets(target, test.imu)
    baseline = MeanTarget(window=60).fit(train.final_wrist).predict(predict_wrist(wrist_model, test.imu))
    assert np.array_equal(np.isnan(predicted), np.isnan(baseline))  # the same windows are scored
    model_mm = np.nanmean(errors_mm(predicted, test.final_wrist))
    baseline_mm = np.nanmean(errors_mm(baseline, test.final_wrist))
    assert model_mm < 0.75 * baseline_mm, (model_mm, baseline_mm)


def test_normalisation_comes_from_the_training_sessions_only(tiny_wrist: Checkpoint, tiny_target: Checkpoint,
                                                              written_dataset: Dataset) -> None:
    arrays = episode_arrays(written_dataset, "train")
    fit_part, val_part = split_by_session(arrays, 1)
    features = select_channels(fit_part.imu, "all")
    inputs, outputs = Normalizer().fit(features), Normalizer().fit(fit_part.wrist)
    model = tiny_wrist.model
    np.testing.assert_allclose(model.input_mean.numpy(), inputs.mean_, rtol=1e-6)
    np.testing.assert_allclose(model.input_scale.numpy(), inputs.scale_, rtol=1e-6)
    np.testing.assert_allclose(model.output_mean.numpy(), outputs.mean_, rtol=1e-6)
    np.testing.assert_allclose(model.output_scale.numpy(), outputs.scale_, rtol=1e-6)
    everything = Normalizer().fit(select_channels(arrays.imu, "all"))
    assert not np.allclose(model.input_mean.numpy(), everything.mean_, rtol=1e-4)  # validation data left out
    targets = Normalizer().fit(fit_part.final_wrist)
    np.testing.assert_allclose(tiny_target.model.output_mean.numpy(), targets.mean_, rtol=1e-6)
    np.testing.assert_allclose(tiny_target.model.output_scale.numpy(), targets.scale_, rtol=1e-6)


def test_same_seed_same_weights_given_the_same_initialisation(small_dataset: Dataset) -> None:
    runs = []
    for _ in range(2):
        torch.manual_seed(123)
        runs.append(weights(train_wrist(small_dataset, TINY_WRIST, TINY_WRIST_TRAIN, progress=False)))
    assert_same_weights(*runs)
    torch.manual_seed(123)
    other_seed = WristTrainConfig(epochs=2, curriculum=DIRECT, seed=1)
    changed = weights(train_wrist(small_dataset, TINY_WRIST, other_seed, progress=False))
    assert not torch.equal(changed["net.0.weight"], runs[0]["net.0.weight"])  # the seed orders the batches


def test_target_training_is_deterministic_with_dropout(written_dataset: Dataset, tiny_wrist: Checkpoint) -> None:
    runs = []
    for _ in range(2):
        torch.manual_seed(5)
        runs.append(weights(train_target(written_dataset, tiny_wrist, TINY_TARGET, TINY_TARGET_TRAIN, progress=False)))
    assert_same_weights(*runs)


def test_same_train_config_seed_gives_identical_weights(small_dataset: Dataset) -> None:
    first = weights(train_wrist(small_dataset, TINY_WRIST, TINY_WRIST_TRAIN, progress=False))
    second = weights(train_wrist(small_dataset, TINY_WRIST, TINY_WRIST_TRAIN, progress=False))
    assert_same_weights(first, second)


@pytest.mark.parametrize(
    ("curriculum", "interrupt_after"),
    [(DIRECT, 2), (CurriculumConfig(block=40, threshold_mm=1000.0), 1)],
    ids=["direct", "mid-curriculum"],
)
def test_resume_equals_an_uninterrupted_run(small_dataset: Dataset, tmp_path: Path, curriculum: CurriculumConfig,
                                            interrupt_after: int) -> None:
    def run(epochs: int, state_dir: Path | None, init_seed: int) -> Checkpoint:
        torch.manual_seed(init_seed)
        config = WristTrainConfig(epochs=epochs, curriculum=curriculum, seed=3)
        return train_wrist(small_dataset, TINY_WRIST, config, state_dir=state_dir, progress=False)

    state = tmp_path / "state"
    interrupted = run(interrupt_after, state, init_seed=0)
    assert {p.suffix for p in state.iterdir()} == {".json", ".safetensors"}
    resumed = run(4, state, init_seed=99)  # a different fresh initialisation: the state must override it
    straight = run(4, None, init_seed=0)
    assert [h["epoch"] for h in resumed.history] == [1, 2, 3, 4]
    assert resumed.history[:interrupt_after] == interrupted.history
    assert resumed.history == straight.history
    assert_same_weights(weights(resumed), weights(straight))
    assert resumed.metrics == straight.metrics
    if curriculum.enabled:
        assert [h["admitted"] for h in resumed.history] == [40, 80, 120, 120]
        assert [h["event"] for h in resumed.history] == ["advance", "completed", "stay", "stay"]


def test_target_resume_equals_an_uninterrupted_run(written_dataset: Dataset, tiny_wrist: Checkpoint,
                                                   tmp_path: Path) -> None:
    def run(epochs: int, state_dir: Path | None, init_seed: int) -> Checkpoint:
        torch.manual_seed(init_seed)
        config = TargetTrainConfig(epochs=epochs, curriculum=DIRECT)
        return train_target(written_dataset, tiny_wrist, TINY_TARGET, config, state_dir=state_dir, progress=False)

    run(1, tmp_path / "state", init_seed=0)
    resumed = run(3, tmp_path / "state", init_seed=7)
    straight = run(3, None, init_seed=0)
    assert [h["epoch"] for h in resumed.history] == [1, 2, 3]
    assert resumed.history == straight.history
    assert_same_weights(weights(resumed), weights(straight))


@pytest.mark.hostile("bad training option")
@pytest.mark.parametrize(("options", "message"), [
    (["--lr", "inf"], "training: learning_rate (--lr) is inf; expected a finite rate > 0, e.g. 0.001"),
    (["--lr", "nan"], "training: learning_rate (--lr) is nan; expected a finite rate > 0, e.g. 0.001"),
    (["--lr", "-1"], "training: learning_rate (--lr) is -1.0; expected a finite rate > 0, e.g. 0.001"),
    (["--epochs", "0"], "training: epochs (--epochs) is 0; expected a whole number from 1 to 100000"),
    (["--curriculum-threshold", "nan"], "curriculum: block and max_epochs_per_stage must be >= 1, threshold_mm finite "
                                        "and > 0 (got block 10, max_epochs_per_stage 10, threshold_mm nan; "
                                        "--curriculum-block, --curriculum-threshold)"),
    (["--hidden", "8,100000"], "wrist model: hidden_sizes must be whole widths from 1 to 2048, got [8, 100000]"),
])
def test_train_refuses_unusable_options(small_dataset_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                        options: list[str], message: str) -> None:
    from imureach.cli import main

    out = tmp_path / "wrist"
    argv = ["train", "wrist", "--data", str(small_dataset_dir), "--out", str(out), "--quiet", "--epochs", "1", *options]
    assert main(argv) == 2
    assert capsys.readouterr().err == f"imureach: error: {message}\n"
    assert not out.exists()


@pytest.mark.hostile("bad training option")
def test_a_diverged_run_writes_no_model(small_dataset_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from imureach.cli import main

    out = tmp_path / "wrist"
    argv = ["train", "wrist", "--data", str(small_dataset_dir), "--out", str(out), "--quiet", "--epochs", "2",
            "--hidden", "8", "--no-curriculum", "--lr", "1e30"]  # finite, but the weights overflow to NaN
    assert main(argv) == 2
    assert capsys.readouterr().err == (f"imureach: error: {out}: not written, the wrist model's weights hold NaN or "
                                       "infinite values (net.0.weight, net.0.bias, net.2.weight and 1 more); the "
                                       "training diverged: lower --lr, or check the data\n")
    assert not out.exists()
