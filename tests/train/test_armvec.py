"""Training the arm-vector model: the label, the prior, the selection, and (the simulator as the
oracle) what separating the shoulder buys where the arm is all the bands can tell."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.data.dataset import Dataset
from imureach.eval.evaluate import evaluate_checkpoint, results_table
from imureach.models.armvec import ArmVecModelConfig
from imureach.models.checkpoint import Checkpoint
from imureach.models.inference import predict_separated
from imureach.sim.config import DonningConfig, ImuConfig
from imureach.sim.simulator import run_simulation, to_dataset
from imureach.train.armvec import SHOULDER, train_armvec
from imureach.train.curriculum import CurriculumConfig
from imureach.train.data import episode_arrays
from imureach.train.wrist import WristTrainConfig
from tests.conftest import small_config


def test_the_prior_is_the_training_shoulder_and_selection_is_on_the_arm_vector(
        tiny_armvec: Checkpoint, written_dataset: Dataset) -> None:
    shoulder = written_dataset.frames(SHOULDER, "train").reshape(-1, 3)
    np.testing.assert_allclose(tiny_armvec.model.shoulder_mean.numpy(), shoulder.mean(axis=0), atol=1e-6)
    np.testing.assert_allclose(tiny_armvec.model.shoulder_std.numpy(), shoulder.std(axis=0), atol=1e-6)
    assert tiny_armvec.metrics["shoulder_prior_m"] == pytest.approx(shoulder.mean(axis=0).tolist(), abs=1e-6)
    assert (tiny_armvec.kind, tiny_armvec.metrics["val_measures"]) == ("armvec", "arm vector")
    train = episode_arrays(written_dataset, "train")
    held_out = train.session == tiny_armvec.metrics["validation_sessions"][0]
    _, arm = predict_separated(tiny_armvec, train.imu[held_out])
    label = train.wrist[held_out] - written_dataset.frames(SHOULDER, "train")[held_out]
    val_mm = 1000 * np.linalg.norm(arm - label, axis=-1).mean()
    assert tiny_armvec.metrics["val_mm"] == pytest.approx(val_mm, rel=1e-4)  # the selected epoch's arm error
    assert val_mm == min(h["val_mm"] for h in tiny_armvec.history)


def test_evaluation_reports_the_wrist_with_the_prior_the_arm_vector_and_the_true_shoulder(
        tiny_armvec: Checkpoint, written_dataset: Dataset) -> None:
    result = evaluate_checkpoint(tiny_armvec, written_dataset, "test")
    test = episode_arrays(written_dataset, "test")
    shoulder = written_dataset.frames(SHOULDER, "test")
    prior_wrist, arm = predict_separated(tiny_armvec, test.imu)
    assert (result.name, result.kind) == ("armvec[all]", "wrist")
    prior_mm = 1000 * np.linalg.norm(prior_wrist - test.wrist, axis=-1).mean()
    assert result.summary.mean_mm == pytest.approx(prior_mm)
    arm_mm = 1000 * np.linalg.norm(arm - (test.wrist - shoulder), axis=-1).mean()
    assert result.info["arm_vector_mm"] == pytest.approx(arm_mm)
    # with the true shoulder the wrist's error is the arm vector's, by construction
    assert result.info["wrist_true_shoulder_mm"] == pytest.approx(arm_mm, rel=1e-5)
    assert result.to_dict()["arm_vector_mm"] == result.info["arm_vector_mm"]
    (row,) = results_table([result])[2:]  # one row: the wrist with the prior, then the other two
    true_mm = result.info["wrist_true_shoulder_mm"]
    assert row.split()[:3] == ["armvec[all]", "wrist", f"{result.summary.mean_mm:.1f}"]
    assert row.split()[-9:] == ["arm", "vector", f"{arm_mm:.1f},", "wrist", "with", "the", "true",
                                "shoulder", f"{true_mm:.1f}"]


@pytest.fixture(scope="module")
def clean_arm_dataset() -> Dataset:
    """Ideal sensors and the bands always put on the same way: the arm vector is all that the
    bands' orientations tell, and the shoulder (the stance) still moves from reach to reach."""
    config = small_config(seed=3, imu=ImuConfig(enabled=False),
                          donning=DonningConfig(axial_std_deg=0.0, tilt_std_deg=0.0, shift_std_m=0.0))
    return to_dataset(run_simulation(config))


def test_with_ideal_sensors_the_arm_vector_is_far_better_known_than_the_wrist(
        clean_arm_dataset: Dataset) -> None:
    train = WristTrainConfig(epochs=12, batch_size=128, learning_rate=3e-3,
                             curriculum=CurriculumConfig(enabled=False))
    model = ArmVecModelConfig(hidden_sizes=(64, 64))
    checkpoint = train_armvec(clean_arm_dataset, model, train, progress=False)
    result = evaluate_checkpoint(checkpoint, clean_arm_dataset, "test")
    shoulder = clean_arm_dataset.frames(SHOULDER, "test")
    stance_mm = 1000 * np.linalg.norm(shoulder - checkpoint.model.shoulder_mean.numpy(), axis=-1).mean()
    # measured: arm vector 30 mm, wrist 83 mm, the shoulder 80 mm from the prior on average
    assert result.info["arm_vector_mm"] < 0.5 * result.summary.mean_mm  # the shoulder's place dominates
    assert result.info["arm_vector_mm"] < 0.6 * stance_mm
    assert result.summary.mean_mm > 0.7 * stance_mm  # the prior cannot know where the person stands
