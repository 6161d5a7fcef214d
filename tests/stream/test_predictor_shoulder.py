"""The streaming predictor's one run-time input for the shoulder: an armvec wrist model uses its
own estimate unless given the shoulder, and streams what batch inference gives with it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from imureach.data.dataset import Dataset
from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.models.export import export_onnx
from imureach.models.inference import predict_separated
from imureach.stream.predictor import PredictorConfig, StreamError, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.train.data import episode_arrays

REPLAY = PredictorConfig(onset="none", trunk_lean=False)  # a stream's own lean aside, it predicts what batch does
GIVEN = (0.05, -0.5, 0.42)


def _wrists(predictor: StreamingPredictor, imu: np.ndarray) -> np.ndarray:
    predictor.reset()
    steps = (predictor.step(ImuSample(values=v, received_s=float(t))) for t, v in enumerate(imu))
    return np.array([p.wrist_m for p in steps])


@pytest.fixture(scope="module")
def exported_armvec(tiny_armvec: Checkpoint, tmp_path_factory: pytest.TempPathFactory) -> Checkpoint:
    folder = save_checkpoint(tiny_armvec, tmp_path_factory.mktemp("exported") / "armvec")
    export_onnx(load_checkpoint(folder))
    return load_checkpoint(folder)


@pytest.mark.parametrize("runtime", ["torch", "onnx"])
def test_the_given_shoulder_replaces_the_estimate_and_streaming_equals_batch(
        exported_armvec: Checkpoint, written_dataset: Dataset, runtime: str) -> None:
    imu = episode_arrays(written_dataset, "test").imu[:2]
    config = dataclasses.replace(REPLAY, runtime=runtime)
    prior = StreamingPredictor(exported_armvec, config)
    given = StreamingPredictor(exported_armvec, dataclasses.replace(config, shoulder_m=GIVEN))
    assert np.isnan(prior.shoulder_m).all() and prior.shoulder_m.shape == (3,)  # the model's own estimate
    np.testing.assert_allclose(given.shoulder_m, GIVEN, atol=1e-7)
    batch_prior, _ = predict_separated(exported_armvec, imu)
    batch_given, _ = predict_separated(exported_armvec, imu, np.array(GIVEN))
    assert np.abs(batch_given - batch_prior).max() > 0.01  # the shoulder given moves the wrist
    for episode in range(len(imu)):
        np.testing.assert_allclose(_wrists(prior, imu[episode]), batch_prior[episode], atol=1e-5)
        np.testing.assert_allclose(_wrists(given, imu[episode]), batch_given[episode], atol=1e-5)


def test_a_target_model_on_an_armvec_wrist_model_streams_with_the_given_shoulder(
        exported_armvec: Checkpoint, written_dataset: Dataset, tmp_path: Path) -> None:
    from imureach.models.inference import predict_targets
    from imureach.train.target import train_target
    from tests.trained_models import TINY_TARGET, TINY_TARGET_TRAIN

    target = train_target(written_dataset, exported_armvec, TINY_TARGET, TINY_TARGET_TRAIN, progress=False)
    imu = episode_arrays(written_dataset, "test").imu[:1]
    wrist, _ = predict_separated(target.wrist, imu, np.array(GIVEN))
    expected = predict_targets(target, imu, wrist)
    predictor = StreamingPredictor(target, dataclasses.replace(REPLAY, shoulder_m=GIVEN))
    predictor.reset()
    targets = [predictor.step(ImuSample(values=v, received_s=0.0)).target_m for v in imu[0]]
    window = TINY_TARGET.window
    np.testing.assert_allclose(np.array(targets[window - 1:]), expected[0, window - 1:], atol=1e-6)


def test_a_shoulder_for_a_model_without_one_and_a_bad_shoulder_are_refused(tiny_wrist: Checkpoint) -> None:
    with pytest.raises(StreamError) as error:
        StreamingPredictor(tiny_wrist, PredictorConfig(shoulder_m=GIVEN))
    assert str(error.value) == ("a shoulder was given, but the wrist model does not keep the shoulder "
                                "separate; drop --shoulder, or use an armvec wrist model "
                                "(`imureach train wrist --kind armvec`)")
    assert StreamingPredictor(tiny_wrist, PredictorConfig()).shoulder_m is None
    for bad in ((0.1, 0.2), (0.1, float("nan"), 0.3)):
        with pytest.raises(InputError, match=r"^shoulder_m must be three finite coordinates in m \(x, y, "):
            PredictorConfig(shoulder_m=bad)


@pytest.mark.parametrize("runtime", ["torch", "onnx"])
def test_an_arm_scale_stretches_the_arm_vector_about_the_shoulder(
        exported_armvec: Checkpoint, written_dataset: Dataset, runtime: str) -> None:
    """wrist = shoulder + scale x arm vector, with the given shoulder and with the model's own."""
    imu = episode_arrays(written_dataset, "test").imu[:1]
    config = dataclasses.replace(REPLAY, runtime=runtime)
    for shoulder in (None, GIVEN):
        wrist, arm = predict_separated(exported_armvec, imu, None if shoulder is None else np.array(shoulder))
        predictor = StreamingPredictor(exported_armvec, dataclasses.replace(config, shoulder_m=shoulder))
        predictor.set_arm_scale(1.1)
        expected = (wrist - arm) + 1.1 * arm
        np.testing.assert_allclose(_wrists(predictor, imu[0]), expected[0], atol=2e-5)
    with pytest.raises(InputError, match=r"arm_scale must be a number from 0.5 to 2"):
        predictor.set_arm_scale(3.0)


def test_an_arm_scale_needs_an_arm_vector(tiny_wrist: Checkpoint) -> None:
    predictor = StreamingPredictor(tiny_wrist, PredictorConfig())
    predictor.set_arm_scale(1.0)  # none: allowed for every model
    with pytest.raises(StreamError, match=r"an arm scale needs a wrist model that keeps the arm vector apart"):
        predictor.set_arm_scale(1.1)
