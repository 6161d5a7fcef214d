"""The recurrent target model: its config, offline and online forward agreeing, a state of fixed size
(the cost of a step independent of how long the reach has run), on PyTorch and in ONNX."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from imureach.data.dataset import Dataset
from imureach.errors import InputError
from imureach.models import registry
from imureach.models.checkpoint import Checkpoint, CheckpointError, load_checkpoint, save_checkpoint
from imureach.models.export import ONNX_FILE, export_onnx, onnx_session
from imureach.models.inference import step_inputs
from imureach.models.recurrent import RecurrentModelConfig, RecurrentTarget
from imureach.models.registry import model_kind
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.train.data import episode_arrays
from tests.models.test_registry import REPLAY, _stats, stream, untrained


def _built(config: RecurrentModelConfig, dataset: Dataset) -> Checkpoint:
    """An untrained recurrent checkpoint on ``config``: seeded weights, an untrained wrist model, and
    the normalisation of the inputs ``config`` names on the training split."""
    checkpoint = untrained("recurrent", dataset)
    kind = model_kind("recurrent")
    channels = kind.channels(config)
    torch.manual_seed(1)
    model = RecurrentTarget(config, kind.n_inputs(config, channels)).eval()
    train = episode_arrays(dataset, "train")
    estimates = registry.predict(checkpoint.wrist, train.imu) if config.uses_positions else None
    model.set_normalization(*_stats(step_inputs(config, train.imu, estimates)), *_stats(train.final_wrist))
    return dataclasses.replace(checkpoint, model=model, channels=channels,
                               wrist=checkpoint.wrist if config.uses_positions else None)


@pytest.mark.parametrize("changes, message", [
    ({"input": "pos"}, "recurrent model: input must be one of ('positions', 'raw+positions', 'raw'), got 'pos'"),
    ({"feature_set": "legs"}, "recurrent model: unknown feature_set 'legs'; choose from"),
    ({"hidden_size": 0}, "recurrent model: hidden_size must be a whole number from 1 to 256, got 0"),
    ({"layers": 4}, "recurrent model: layers must be a whole number from 1 to 3, got 4"),
    ({"time_horizon": 2.5}, "recurrent model: time_horizon must be a whole number from 1 to 6000, got 2.5"),
    ({"dropout": float("nan")}, "recurrent model: dropout must be in [0, 1), got nan"),
    ({"time_input": 1}, "recurrent model: time_input must be true or false, got 1"),
])
def test_a_bad_config_is_refused_with_the_field_named(changes: dict, message: str) -> None:
    with pytest.raises(InputError) as error:
        RecurrentModelConfig(**changes)
    assert str(error.value).startswith(message)


def test_the_kind_predicts_from_the_first_sample_and_is_labelled_by_its_input() -> None:
    kind = model_kind("recurrent")
    assert kind.history(RecurrentModelConfig()) == 1 and kind.family == registry.TARGET
    assert kind.label(RecurrentModelConfig()) == "recurrent[positions]"
    assert kind.label(RecurrentModelConfig(input="raw+positions", feature_set="accel")) == \
        "recurrent[raw+positions:accel]"
    assert kind.needs_wrist(RecurrentModelConfig()) and not kind.needs_wrist(RecurrentModelConfig(input="raw"))


@pytest.mark.parametrize("config", [
    RecurrentModelConfig(input="raw+positions", feature_set="wrist_only", layers=1, hidden_size=8),
    RecurrentModelConfig(input="raw", feature_set="accel", hidden_size=8, time_input=False),
    RecurrentModelConfig(hidden_size=8, layers=3, time_horizon=20),  # the count held at 20 of 120 samples
])
def test_online_steps_equal_the_offline_sequence(config: RecurrentModelConfig, written_dataset: Dataset) -> None:
    checkpoint = _built(config, written_dataset)
    imu = episode_arrays(written_dataset, "test").imu[:2]
    batch = registry.predict(checkpoint, imu)
    assert np.isfinite(batch).all()
    np.testing.assert_allclose(stream(checkpoint, imu[1]), batch[1], atol=1e-6)


def test_the_state_counts_the_samples_and_holds_at_the_horizon(written_dataset: Dataset) -> None:
    config = RecurrentModelConfig(hidden_size=4, layers=2, time_horizon=5)
    model = _built(config, written_dataset).model
    state = torch.from_numpy(model.initial_state(1))
    assert state.shape == (1, 2 * 4 + 1)
    counts = []
    with torch.no_grad():
        for _ in range(8):
            _, state = model.step(torch.zeros(1, 3), state)
            counts.append(float(state[0, -1]))
    assert counts == [1.0, 2.0, 3.0, 4.0, 5.0, 5.0, 5.0, 5.0]


def test_the_time_input_changes_what_a_rest_pose_predicts(written_dataset: Dataset) -> None:
    """The same input held still gives other targets as the reach goes on: the model reads its clock."""
    checkpoint = untrained("recurrent", written_dataset)
    still = np.repeat(episode_arrays(written_dataset, "test").imu[:1, :1], 60, axis=1)
    with_time = registry.predict(checkpoint, still)[0]
    without = registry.predict(_built(RecurrentModelConfig(time_input=False), written_dataset), still)[0]
    assert np.abs(np.diff(with_time[-20:], axis=0)).max() > 10 * np.abs(np.diff(without[-20:], axis=0)).max()


def test_the_exported_graph_takes_a_block_of_samples_and_a_fixed_state(written_dataset: Dataset,
                                                                        tmp_path: Path) -> None:
    """The graph's inputs do not grow with the reach: a block of samples (one per sample in a stream)
    and the state; a block of L gives what L calls of one give; a stream far longer than the
    training episodes gives the batch predictions on ONNX Runtime."""
    import onnx

    checkpoint = load_checkpoint(save_checkpoint(untrained("recurrent", written_dataset), tmp_path / "r"))
    export_onnx(checkpoint)
    graph = onnx.load(str(tmp_path / "r" / ONNX_FILE)).graph
    state_size = RecurrentModelConfig().state_size

    def shapes(values):
        return {v.name: [d.dim_param or d.dim_value for d in v.type.tensor_type.shape.dim] for v in values}

    assert shapes(graph.input) == {"inputs": ["batch", "samples", 3], "state": ["batch", state_size]}
    session = onnx_session(tmp_path / "r" / ONNX_FILE)
    block = np.random.default_rng(3).normal(0.0, 0.3, (1, 21, 3)).astype(np.float32)
    state = checkpoint.model.initial_state(1)
    for k in range(21):
        target, state = session.run(None, {"inputs": block[:, k:k + 1], "state": state})
    assert target.shape == (1, 3) and state.shape == (1, state_size)  # the next step's input, same size
    at_once = session.run(None, {"inputs": block, "state": checkpoint.model.initial_state(1)})
    np.testing.assert_allclose(at_once[0], target, atol=1e-6)
    np.testing.assert_allclose(at_once[1], state, atol=1e-6)
    assert state[0, -1] == 21.0  # the count advanced by the block's length
    imu = episode_arrays(written_dataset, "test").imu[:3].reshape(1, -1, 18)  # 3 episodes in a row: 360 samples
    never_held = dataclasses.replace(REPLAY, runtime="onnx", hold_after_s=None)  # predicted to the last sample
    expected = registry.predict(checkpoint, imu)[0]
    on_onnx = stream(load_checkpoint(tmp_path / "r"), imu[0], never_held)
    np.testing.assert_allclose(on_onnx, expected, atol=1e-5)


def test_a_graph_of_one_sample_per_call_is_refused_with_the_fix(written_dataset: Dataset, tmp_path: Path) -> None:
    """A stateful model exported by an earlier version (its graph took one sample, (B, n_in)) names
    the re-export, instead of failing on the first sample of a stream."""
    import onnx

    from imureach.models.export import MODEL_KEY, WEIGHTS_KEY
    from imureach.stream.runtime import OnnxRuntime

    checkpoint = load_checkpoint(save_checkpoint(untrained("recurrent", written_dataset), tmp_path / "r"))

    class OneSample(torch.nn.Module):
        def __init__(self, model: RecurrentTarget) -> None:
            super().__init__()
            self.model = model

        def forward(self, inputs: torch.Tensor, state: torch.Tensor):
            return self.model.step(inputs, state)

    path = tmp_path / "r" / ONNX_FILE
    probe = (torch.zeros(1, 3), torch.from_numpy(checkpoint.model.initial_state(1)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's notes on GRU batch sizes
        torch.onnx.export(OneSample(checkpoint.model).eval(), probe, str(path), input_names=["inputs", "state"],
                          output_names=["outputs", "next_state"], opset_version=17, dynamo=False)
    graph = onnx.load(str(path))
    onnx.helper.set_model_props(graph, {WEIGHTS_KEY: checkpoint.weights_hash, MODEL_KEY: checkpoint.model_hash})
    onnx.save(graph, str(path))
    with pytest.raises(CheckpointError) as raised:
        OnnxRuntime(checkpoint)
    assert str(raised.value) == (
        f"{path}: exported by an earlier version of imureach, whose graph takes other inputs (for a stateful "
        f"model, one sample per call, not a block); re-export with `imureach export {tmp_path / 'r'}`")
    export_onnx(checkpoint)  # the fix it names
    outputs = OnnxRuntime(checkpoint)(np.zeros((1, 1, 3), np.float32), checkpoint.model.initial_state(1))
    assert outputs[0].shape == (1, 3)


def test_a_reach_found_late_is_replayed_from_its_start(written_dataset: Dataset) -> None:
    """With onset detection the predictor starts the reach before the sample that confirmed it; the
    targets then equal the batch predictions of the stream cut at the reach's start."""
    checkpoint = untrained("recurrent", written_dataset)
    imu = episode_arrays(written_dataset, "test").imu[0]
    samples = np.concatenate([np.repeat(imu[:1], 60, axis=0), imu])
    predictor = StreamingPredictor(checkpoint, PredictorConfig())
    predictions = [predictor.step(ImuSample(values=v, received_s=0.0)) for v in samples]
    onset = next(t for t, p in enumerate(predictions) if "onset" in p.flags)
    start = onset - predictions[onset].reach_samples + 1
    assert start < onset and all(p.target_m is None for p in predictions[:onset])
    expected = registry.predict(checkpoint, samples[None, start:])[0]
    np.testing.assert_allclose(np.array([p.target_m for p in predictions[onset:]]), expected[onset - start:],
                               atol=1e-6)
