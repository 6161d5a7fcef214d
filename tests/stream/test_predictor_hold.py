"""PredictorConfig.hold_shoulder: the armvec model's own shoulder held through a reach at its mean
over the rest before it; a given shoulder still wins, a calibration's estimate is not held, and a
model without a shoulder refuses it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from imureach.data.dataset import Dataset
from imureach.models.checkpoint import Checkpoint
from imureach.stream.predictor import HOLD_SHOULDER_S, PredictorConfig, StreamError, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.train.data import episode_arrays

HOLD = PredictorConfig(onset="none", hold_shoulder=True, trunk_lean=False)


def _wrists(predictor: StreamingPredictor, imu: np.ndarray) -> np.ndarray:
    predictor.reset()
    return np.array([predictor.step(ImuSample(values=v, received_s=k / 60)).wrist_m for k, v in enumerate(imu)])


def _own_shoulders_and_arms(predictor: StreamingPredictor, imu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    arms = np.array([predictor.wrist_estimate(v, shoulder_m=np.zeros(3)) for v in imu])
    return np.array([predictor.wrist_estimate(v) for v in imu]) - arms, arms


def test_the_own_shoulder_is_held_at_its_rest_mean(tiny_armvec: Checkpoint, written_dataset: Dataset) -> None:
    imu = episode_arrays(written_dataset, "test").imu[:2]
    predictor = StreamingPredictor(tiny_armvec, HOLD)
    rest = round(HOLD_SHOULDER_S * predictor.sample_rate_hz)
    for episode in imu:
        shoulders, arms = _own_shoulders_and_arms(predictor, episode)
        running = np.cumsum(shoulders[:rest], axis=0) / np.arange(1, rest + 1)[:, None]
        held = np.concatenate([running, np.repeat(running[-1:], len(episode) - rest, axis=0)])
        wrists = _wrists(predictor, episode)
        np.testing.assert_allclose(wrists, held + arms, atol=2e-6)
        assert np.abs(shoulders[rest:] - held[rest:]).max() > 1e-3  # the model's own moves; the held does not
    plain = StreamingPredictor(tiny_armvec, dataclasses.replace(HOLD, hold_shoulder=False))
    shoulders, arms = _own_shoulders_and_arms(plain, imu[0])
    np.testing.assert_allclose(_wrists(plain, imu[0]), shoulders + arms, atol=2e-6)  # each sample's own


def test_a_given_shoulder_wins_and_estimates_are_not_held(tiny_armvec: Checkpoint, written_dataset: Dataset) -> None:
    imu = episode_arrays(written_dataset, "test").imu[0]
    given = (0.05, -0.5, 0.42)
    held = StreamingPredictor(tiny_armvec, dataclasses.replace(HOLD, shoulder_m=given))
    plain = StreamingPredictor(tiny_armvec, dataclasses.replace(HOLD, shoulder_m=given, hold_shoulder=False))
    np.testing.assert_array_equal(_wrists(held, imu), _wrists(plain, imu))
    own = StreamingPredictor(tiny_armvec, HOLD)
    _wrists(own, imu[:20])  # a rest held
    reference = StreamingPredictor(tiny_armvec, dataclasses.replace(HOLD, hold_shoulder=False))
    np.testing.assert_array_equal(own.wrist_estimate(imu[30]), reference.wrist_estimate(imu[30]))


def test_holding_needs_a_model_that_keeps_the_shoulder(tiny_wrist: Checkpoint) -> None:
    with pytest.raises(StreamError) as error:
        StreamingPredictor(tiny_wrist, HOLD)
    assert str(error.value) == ("holding the shoulder needs a wrist model that keeps the shoulder separate (kind "
                                "armvec); drop --hold-shoulder")
