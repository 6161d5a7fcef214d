"""The body as a wrist model's input: parsing and checking a participant's measures, and an armvec
model with body inputs through its checkpoint, its ONNX graph, batch inference and the streaming
predictor (the body given, or the model's reference body where none is)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from imureach.config import ConfigError
from imureach.data.dataset import Dataset
from imureach.data.schema import IMU_CHANNELS
from imureach.errors import InputError
from imureach.models.armvec import ArmVecMLP, ArmVecModelConfig
from imureach.models.body import body_of, check_body, parse_body, read_participant, with_body
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.models.export import export_onnx
from imureach.models.inference import predict_separated
from imureach.models.registry import model_kind, predict
from imureach.sim.config import PAPER_PARTICIPANTS
from imureach.stream.predictor import PredictorConfig, StreamError, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.train.data import episode_arrays

P2 = np.array([1.88, 0.335, 0.303], np.float32)
REFERENCE = np.array([1.72, 0.30, 0.28])  # the training bodies' mean, as training leaves it


def test_a_body_is_three_human_measures_in_metres() -> None:
    np.testing.assert_array_equal(body_of(PAPER_PARTICIPANTS["p2"]), P2)
    np.testing.assert_array_equal(parse_body("1.88,0.335,0.303"), P2)
    samples = np.zeros((2, 5, 4), np.float32)
    joined = with_body(samples, np.stack([P2, 2 * P2]))  # one body per episode
    assert joined.shape == (2, 5, 7)
    np.testing.assert_array_equal(joined[1, 3, 4:], 2 * P2)
    with pytest.raises(InputError) as error:
        parse_body("1.88,0.335")
    assert str(error.value) == ("--body 1.88,0.335 must be three numbers in m: height, upper arm, forearm "
                                "(e.g. 1.75,0.29,0.285); got [1.88, 0.335]")
    with pytest.raises(InputError) as error:
        parse_body("188,33.5,30.3")  # centimetres
    assert str(error.value) == ("--body 188,33.5,30.3: height_m = 188 is not a human measure (expected 1 to 2.3 m, "
                                "e.g. 1.75,0.29,0.285)")
    with pytest.raises(InputError, match="^body: upper_arm_m = 0.9 is not a human measure"):
        check_body([1.8, 0.9, 0.3])
    for bad in ("1.8,x,0.3", "1.8,nan,0.3"):
        with pytest.raises(InputError, match="must be three numbers in m"):
            parse_body(bad)


def test_a_participant_file_is_read_as_the_dataset_writes_participants(tmp_path: Path) -> None:
    path = tmp_path / "p2.json"
    path.write_text(json.dumps({"name": "p2", "height_m": 1.88, "upper_arm_m": 0.335, "forearm_m": 0.303}))
    assert read_participant(path) == PAPER_PARTICIPANTS["p2"]
    path.write_text(json.dumps({"name": "p2", "height": 1.88, "upper_arm_m": 0.335, "forearm_m": 0.303}))
    with pytest.raises(ConfigError, match=r"^participant file .*p2.json: unknown key\(s\) \['height'\]"):
        read_participant(path)


def _body_model(n_channels: int = 18) -> ArmVecMLP:
    torch.manual_seed(0)
    config = ArmVecModelConfig(hidden_sizes=(16,), shoulder_hidden_sizes=(16,), body_inputs=True)
    model = ArmVecMLP(config, n_channels + 3).eval()
    mean = np.concatenate([np.zeros(n_channels), REFERENCE])
    scale = np.concatenate([np.full(n_channels, 20.0), [0.1, 0.02, 0.02]])
    model.set_normalization(mean, scale, [0.0, 0.3, -0.1], [0.2, 0.2, 0.2])
    model.shoulder_head.set_normalization(mean, scale, [0.05, -0.33, 0.4], [0.05, 0.02, 0.1])
    model.set_shoulder_prior([0.05, -0.33, 0.4], [0.05, 0.02, 0.1])
    return model


@pytest.fixture(scope="module")
def body_checkpoint(written_dataset: Dataset, tmp_path_factory: pytest.TempPathFactory) -> Checkpoint:
    kind = model_kind("armvec")
    model = _body_model()
    checkpoint = Checkpoint(model=model, kind="armvec", channels=kind.channels(model.config),
                            sample_rate_hz=written_dataset.meta.sample_rate_hz,
                            data_hash=written_dataset.meta.content_hash)
    folder = save_checkpoint(checkpoint, tmp_path_factory.mktemp("body") / "armvec")
    export_onnx(load_checkpoint(folder))
    return load_checkpoint(folder)


def test_the_body_is_an_input_of_the_model_and_its_reference_stands_in_for_none(
        body_checkpoint: Checkpoint, written_dataset: Dataset) -> None:
    kind = model_kind("armvec")
    assert kind.takes_body(body_checkpoint.model.config) and not kind.takes_body(ArmVecModelConfig())
    assert kind.label(body_checkpoint.model.config) == "armvec[all+body]"
    np.testing.assert_allclose(body_checkpoint.model.reference_body(), REFERENCE, atol=1e-7)
    imu = episode_arrays(written_dataset, "test").imu[:2]
    default = predict(body_checkpoint, imu)
    np.testing.assert_array_equal(predict(body_checkpoint, imu, REFERENCE.astype(np.float32)), default)
    tall = predict(body_checkpoint, imu, P2)
    assert np.abs(tall - default).max() > 1e-3  # the body moves the estimate
    per_episode = predict(body_checkpoint, imu, np.stack([P2, REFERENCE.astype(np.float32)]))
    np.testing.assert_array_equal(per_episode[0], tall[0])
    np.testing.assert_array_equal(per_episode[1], default[1])
    wrist, arm = predict_separated(body_checkpoint, imu, body=P2)
    np.testing.assert_allclose(wrist, tall, atol=1e-6)
    samples = torch.from_numpy(with_body(imu[..., [IMU_CHANNELS.index(c) for c in body_checkpoint.channels]], P2))
    with torch.no_grad():
        np.testing.assert_allclose(arm, body_checkpoint.model.arm_vector(samples).numpy(), atol=1e-6)


@pytest.mark.parametrize("runtime", ["torch", "onnx"])
def test_streaming_with_the_body_given_equals_batch(body_checkpoint: Checkpoint, written_dataset: Dataset,
                                                    runtime: str) -> None:
    imu = episode_arrays(written_dataset, "test").imu[0]
    for body in (None, tuple(float(v) for v in P2)):
        predictor = StreamingPredictor(body_checkpoint, PredictorConfig(onset="none", runtime=runtime, body_m=body))
        np.testing.assert_allclose(predictor.body_m, REFERENCE if body is None else P2, atol=1e-7)
        streamed = np.array([predictor.step(ImuSample(values=v, received_s=float(t))).wrist_m
                             for t, v in enumerate(imu)])
        expected = predict(body_checkpoint, imu[None], None if body is None else P2)[0]
        np.testing.assert_allclose(streamed, expected, atol=1e-5)


def test_a_body_for_a_model_without_body_inputs_and_a_bad_body_are_refused(tiny_wrist: Checkpoint) -> None:
    with pytest.raises(StreamError) as error:
        StreamingPredictor(tiny_wrist, PredictorConfig(body_m=tuple(float(v) for v in P2)))
    assert str(error.value) == ("a body was given, but the wrist model has no body inputs; drop --body, or use "
                                "a wrist model trained with them (`imureach train wrist --kind armvec "
                                "--body-inputs`)")
    assert StreamingPredictor(tiny_wrist, PredictorConfig()).body_m is None
    with pytest.raises(InputError, match=r"^body_m: height_m = 17.5 is not a human measure \(expected 1 to 2.3 m"):
        dataclasses.replace(PredictorConfig(), body_m=(17.5, 0.29, 0.285))


def test_the_rendezvous_study_gives_each_participant_s_body_to_a_model_that_takes_one(
        body_checkpoint: Checkpoint, tiny_wrist: Checkpoint) -> None:
    from imureach.robot.rendezvous import participant_body
    from imureach.robot.study import StudyConfig, make_predictor

    body = participant_body(body_checkpoint, "p2")
    np.testing.assert_allclose(body, P2, atol=1e-7)
    np.testing.assert_allclose(make_predictor(body_checkpoint, StudyConfig(), body).body_m, P2, atol=1e-7)
    assert participant_body(tiny_wrist, "p2") is None


def test_a_known_shoulder_replaces_the_estimate_reach_by_reach_and_is_refused_without_a_shoulder_input(
        body_checkpoint: Checkpoint, tiny_wrist: Checkpoint, written_dataset: Dataset) -> None:
    from imureach.robot.rendezvous import check_shoulder_known
    from imureach.robot.study import StudyConfig, make_predictor, stream_predictions

    imu = episode_arrays(written_dataset, "test").imu[0]
    predictor = make_predictor(body_checkpoint, StudyConfig())
    own = stream_predictions(predictor, imu, 60.0).wrists
    shoulder = np.array([0.02, -0.45, 0.38])
    predictor.set_shoulder(shoulder)
    known = stream_predictions(predictor, imu, 60.0).wrists
    samples = torch.from_numpy(with_body(imu[:, [IMU_CHANNELS.index(c) for c in body_checkpoint.channels]],
                                         REFERENCE.astype(np.float32)))
    with torch.no_grad():
        arm = body_checkpoint.model.arm_vector(samples).numpy()
    np.testing.assert_allclose(known, arm + shoulder, atol=1e-5)
    # tracked: a shoulder given at every sample (a NaN row keeps the one before)
    path = shoulder + np.linspace(0.0, 0.06, len(imu))[:, None] * np.array([0.0, 1.0, -0.5])
    path[5] = np.nan
    tracked = stream_predictions(predictor, imu, 60.0, shoulder_m=path).wrists
    path[5] = path[4]
    np.testing.assert_allclose(tracked, arm + path, atol=1e-5)
    predictor.set_shoulder(None)  # back to the model's own estimate
    np.testing.assert_allclose(stream_predictions(predictor, imu, 60.0).wrists, own, atol=0)
    with pytest.raises(InputError, match="^shoulder_m must be three finite coordinates"):
        predictor.set_shoulder([0.0, np.nan, 0.3])
    with pytest.raises(InputError) as error:
        check_shoulder_known(tiny_wrist, StudyConfig(shoulder="known"))
    assert str(error.value) == ("a known shoulder needs a wrist model that keeps the shoulder separate (kind armvec); "
                                "this checkpoint has a 'wrist' wrist model: drop --shoulder-known, or use "
                                "--wrist-kind armvec")
    with pytest.raises(InputError, match="^shoulder must be one of estimate, known, tracked, got 'true'$"):
        StudyConfig(shoulder="true")
    with pytest.raises(InputError, match="^a tracked shoulder leaves nothing to calibrate: drop --shoulder-tracked"):
        StudyConfig(shoulder="tracked", self_calibrate=True)
