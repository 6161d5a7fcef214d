"""The model registry: every registered kind is built, saved, loaded, exported, evaluated and
streamed (equal to its batch predictions), so a new kind is tested the moment it is registered;
two kinds registered by a test alone prove that a new kind needs nothing else; the steppers."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from imureach.data.dataset import Dataset
from imureach.data.schema import IMU_CHANNELS
from imureach.errors import InputError
from imureach.eval.evaluate import evaluate_checkpoint
from imureach.models import registry
from imureach.models.checkpoint import Checkpoint, CheckpointError, load_checkpoint, save_checkpoint
from imureach.models.export import ONNX_FILE, export_onnx
from imureach.models.inference import step_inputs
from imureach.models.registry import MODEL_KINDS, TARGET, WRIST, ModelKind, model_kind
from imureach.models.stepper import StateStepper, WindowStepper
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.train.data import episode_arrays
from tests.models.toy_kinds import LINEAR_WRIST, RECURRENT_TARGET

BUILT_IN = tuple(MODEL_KINDS)  # at collection: the package's own kinds
REPLAY = PredictorConfig(onset="none")


def _stats(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    flat = values.reshape(-1, values.shape[-1]).astype(np.float64)
    return flat.mean(axis=0), flat.std(axis=0) + 1e-3


def untrained(name: str, dataset: Dataset, wrist_kind: str = "wrist") -> Checkpoint:
    """A checkpoint of kind ``name`` with its default config, seeded weights and the data's
    normalisation, as training would leave it; a target kind on positions gets a ``wrist_kind``."""
    kind = model_kind(name)
    config = kind.config_type()
    channels = kind.channels(config)
    torch.manual_seed(0)
    model = kind.build(config, kind.n_inputs(config, channels)).eval()
    wrist = untrained(wrist_kind, dataset) if kind.needs_wrist(config) else None
    train = episode_arrays(dataset, "train")
    if kind.family == WRIST:
        inputs, outputs = train.imu[..., [IMU_CHANNELS.index(c) for c in channels]], train.wrist
    else:
        inputs = step_inputs(config, train.imu, registry.predict(wrist, train.imu) if wrist else None)
        outputs = train.final_wrist
    model.set_normalization(*_stats(inputs), *_stats(outputs))
    if getattr(model, "shoulder_head", None) is not None:  # an armvec model's shoulder head, on the shoulder
        shoulder = dataset.frames(("shoulder_x", "shoulder_y", "shoulder_z"), "train")
        model.shoulder_head.set_normalization(*_stats(inputs), *_stats(shoulder))
    return Checkpoint(model=model, kind=name, channels=channels, sample_rate_hz=dataset.meta.sample_rate_hz,
                      data_hash=dataset.meta.content_hash, wrist=wrist)


def stream(checkpoint: Checkpoint, imu: np.ndarray, config: PredictorConfig = REPLAY) -> np.ndarray:
    """(T, 3) what the predictor publishes for one episode (the target, or the wrist for a wrist
    estimator), NaN where it publishes none."""
    predictor = StreamingPredictor(checkpoint, config)
    out = np.full((len(imu), 3), np.nan, dtype=np.float32)
    for t, values in enumerate(imu):
        p = predictor.step(ImuSample(values=values, received_s=float(t)))
        value = p.wrist_m if checkpoint.family == WRIST else p.target_m
        if value is not None:
            out[t] = value
    return out


def check_kind(name: str, dataset: Dataset, folder: Path, wrist_kind: str = "wrist") -> None:
    """Build, save, load, export, evaluate and stream a kind: each step agrees with the one before."""
    kind = model_kind(name)
    built = untrained(name, dataset, wrist_kind)
    imu = episode_arrays(dataset, "test").imu[:2]
    batch = registry.predict(built, imu)
    first = kind.history(built.model.config)
    assert batch.shape == imu.shape[:2] + (3,)
    assert np.isnan(batch[:, :first - 1]).all() and np.isfinite(batch[:, first - 1:]).all()

    loaded = load_checkpoint(save_checkpoint(built, folder))
    assert (loaded.kind, loaded.family, loaded.model.config) == (name, kind.family, kind.config_type())
    assert loaded.model_hash == built.model_hash != ""
    assert json.loads((folder / "checkpoint.json").read_text())["kind"] == name
    np.testing.assert_array_equal(registry.predict(loaded, imu), batch)
    if kind.needs_wrist(loaded.model.config):
        assert loaded.wrist is not None and loaded.wrist.kind == wrist_kind

    result = evaluate_checkpoint(loaded, dataset, "test")
    assert (result.name, result.kind) == (kind.label(loaded.model.config), kind.family)

    files = export_onnx(loaded)
    assert files[0] == folder / ONNX_FILE and len(files) == 1 + (loaded.wrist is not None)
    exported = load_checkpoint(folder)
    for episode in range(len(imu)):
        streamed = stream(exported, imu[episode])
        np.testing.assert_allclose(streamed, batch[episode], atol=1e-6)  # 1e-3 mm; NaN where none
        on_onnx = stream(exported, imu[episode], dataclasses.replace(REPLAY, runtime="onnx"))
        np.testing.assert_allclose(on_onnx, batch[episode], atol=1e-5)


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_registered_kind_builds_saves_loads_exports_and_streams_as_batch(
        name: str, written_dataset: Dataset, tmp_path: Path) -> None:
    check_kind(name, written_dataset, tmp_path / name)


@pytest.mark.parametrize("name", [name for name in BUILT_IN if model_kind(name).step_blocks])
def test_a_kind_of_blocks_replays_a_reach_found_late_on_onnx_as_the_batch(name: str, written_dataset: Dataset,
                                                                         tmp_path: Path) -> None:
    """On ONNX Runtime, the replay of a reach found late (one call on a block of 21 samples, then
    blocks of one) gives the batch predictions of the episode cut at the reach's start: the graph
    keeps no block length of its own (its export's probe is 3)."""
    exported = load_checkpoint(save_checkpoint(untrained(name, written_dataset), tmp_path / name))
    export_onnx(exported)
    imu = episode_arrays(written_dataset, "test").imu[0]
    samples = np.concatenate([np.repeat(imu[:1], 60, axis=0), imu])
    predictor = StreamingPredictor(load_checkpoint(tmp_path / name), PredictorConfig(runtime="onnx"))
    predictions = [predictor.step(ImuSample(values=v, received_s=0.0)) for v in samples]
    onset = next(t for t, p in enumerate(predictions) if "onset" in p.flags)
    start = onset - predictions[onset].reach_samples + 1
    assert onset - start == 20  # 0.3 s before the motion and the 3 samples that confirmed it
    expected = registry.predict(exported, samples[None, start:])[0]
    np.testing.assert_allclose(np.array([p.target_m for p in predictions[onset:]]), expected[onset - start:],
                               atol=1e-5)


def test_a_new_kind_of_each_family_plugs_in_at_the_registry_alone(toy_kinds, written_dataset: Dataset,
                                                                  tmp_path: Path) -> None:
    """A linear wrist estimator, and a stateful target model (its state an ONNX input and output)
    that reads it, registered by this test only."""
    check_kind(LINEAR_WRIST, written_dataset, tmp_path / "linear")
    check_kind(RECURRENT_TARGET, written_dataset, tmp_path / "recurrent", wrist_kind=LINEAR_WRIST)
    meta = json.loads((tmp_path / "recurrent" / "wrist" / "checkpoint.json").read_text())
    assert meta["kind"] == LINEAR_WRIST  # a wrist estimator of another kind inside a target checkpoint


def test_a_stateful_kind_replays_a_reach_found_late(toy_kinds, written_dataset: Dataset) -> None:
    """Onset detection confirms a reach after its motion began: the stateful model is run from the
    reach's start, so its targets equal the batch predictions of the episode cut there."""
    checkpoint = untrained(RECURRENT_TARGET, written_dataset, LINEAR_WRIST)
    imu = episode_arrays(written_dataset, "test").imu[0]
    rest = 60
    predictor = StreamingPredictor(checkpoint, PredictorConfig())
    predictions = [predictor.step(ImuSample(values=v, received_s=0.0))
                   for v in np.concatenate([np.repeat(imu[:1], rest, axis=0), imu])]
    onset = next(t for t, p in enumerate(predictions) if "onset" in p.flags)
    start = onset - predictions[onset].reach_samples + 1
    assert start < onset  # the reach began before it was confirmed
    assert all(p.target_m is None for p in predictions[:onset])
    padded = np.concatenate([np.repeat(imu[:1], rest, axis=0), imu])[None, start:]
    expected = registry.predict(checkpoint, padded)[0]
    np.testing.assert_allclose(np.array([p.target_m for p in predictions[onset:]]), expected[onset - start:],
                               atol=1e-6)


def test_unknown_and_duplicate_kinds_are_refused() -> None:
    with pytest.raises(InputError) as error:
        model_kind("lstm9")
    assert str(error.value) == ("unknown model kind 'lstm9' (expected one of 'wrist', 'target', 'armvec', "
                                "'recurrent', 'posterior')")
    with pytest.raises(InputError, match="^model kind 'wrist' is registered already$"):
        registry.register(MODEL_KINDS["wrist"])
    family = r"^model kind 'x': family must be one of \('wrist', 'target'\), got 'arm'$"
    with pytest.raises(InputError, match=family):
        dataclasses.replace(MODEL_KINDS["wrist"], name="x", family="arm")
    with pytest.raises(InputError, match="^model kind 'x': a target kind has a stepper, a wrist kind none$"):
        dataclasses.replace(MODEL_KINDS["target"], name="x", stepper=None)
    with pytest.raises(InputError, match="^model kind 'x': only a wrist kind takes a shoulder or a body$"):
        dataclasses.replace(MODEL_KINDS["target"], name="x", takes_shoulder=True)
    assert {k.family for k in MODEL_KINDS.values()} == {WRIST, TARGET}
    assert all(isinstance(k, ModelKind) for k in MODEL_KINDS.values())


def test_a_checkpoint_of_an_unregistered_kind_is_refused(toy_kinds, written_dataset: Dataset,
                                                         tmp_path: Path) -> None:
    folder = save_checkpoint(untrained(LINEAR_WRIST, written_dataset), tmp_path / "linear")
    registry.MODEL_KINDS.pop(LINEAR_WRIST)  # as an imureach without that kind would read it
    try:
        with pytest.raises(CheckpointError) as error:
            load_checkpoint(folder)
    finally:
        registry.register(toy_kinds[0])
    assert str(error.value) == (f"{folder / 'checkpoint.json'}: kind is 'toy_linear_wrist' (expected one of "
                                "'wrist', 'target', 'armvec', 'recurrent', 'posterior', 'toy_recurrent_target'); "
                                "restore the checkpoint or retrain")


def test_a_target_checkpoint_refuses_a_target_model_as_its_wrist_model(written_dataset: Dataset,
                                                                       tmp_path: Path) -> None:
    folder = save_checkpoint(untrained("target", written_dataset), tmp_path / "target")
    shutil.rmtree(folder / "wrist")
    shutil.copytree(folder, tmp_path / "copy")
    shutil.copytree(tmp_path / "copy", folder / "wrist")  # a target model where the wrist model belongs
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(folder)
    assert str(error.value) == (f"{folder / 'wrist'}: holds a target model, expected the wrist model; "
                                "restore the checkpoint or retrain")


def _summing(inputs: np.ndarray, state: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
    """A fake graph: a window's sum over time, or a running sum as the state."""
    if state is None:
        return (inputs.sum(axis=1),)
    total = state + inputs
    return total, total


def test_the_window_stepper_reads_the_last_window() -> None:
    stepper = WindowStepper(_summing, window=3, n_inputs=1)
    assert stepper.first == 3
    stepper.warm()  # nothing pushed: nothing to run
    for value in (1.0, 2.0, 4.0, 8.0, 16.0):
        stepper.push(np.array([value], np.float32))
    assert stepper.predict().tolist() == [28.0]  # 4 + 8 + 16


def test_the_state_stepper_starts_a_reach_in_the_past_and_forgets_on_reset() -> None:
    stepper = StateStepper(_summing, np.zeros((1, 1), np.float32), n_inputs=1, lookback=3)
    assert stepper.first == 1
    for value in (1.0, 2.0, 4.0, 8.0):
        stepper.push(np.array([value], np.float32))  # no reach yet: only kept
    stepper.start(2)  # the reach began with the sample of 4
    assert stepper.predict().tolist() == [12.0]
    stepper.warm()
    stepper.push(np.array([16.0], np.float32))
    assert stepper.predict().tolist() == [28.0]
    stepper.reset()
    stepper.start(0)
    stepper.push(np.array([32.0], np.float32))
    assert stepper.predict().tolist() == [32.0]
    with pytest.raises(ValueError, match="a reach 5 samples back is beyond the 4 kept"):
        stepper.start(5)


def test_a_stepper_in_blocks_replays_a_late_reach_in_one_call() -> None:
    """A graph that takes blocks: the replay of a reach found late is one call on (1, L, n_in), each
    later sample a block of one, and the targets those of one sample per call."""
    calls: list[tuple[int, ...]] = []

    def summing_blocks(inputs: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        calls.append(inputs.shape)
        total = state + inputs.sum(axis=1)
        return total, total

    stepper = StateStepper(summing_blocks, np.zeros((1, 1), np.float32), n_inputs=1, lookback=3, blocks=True)
    for value in (1.0, 2.0, 4.0, 8.0):
        stepper.push(np.array([value], np.float32))
    assert calls == []  # no reach yet: only kept
    stepper.start(3)  # the reach began with the sample of 2
    assert calls == [(1, 3, 1)] and stepper.predict().tolist() == [14.0]
    stepper.warm()
    stepper.push(np.array([16.0], np.float32))
    assert calls[1:] == [(1, 1, 1), (1, 1, 1)] and stepper.predict().tolist() == [30.0]
    stepper.start(0)  # a reach from the next sample: nothing to run
    assert len(calls) == 3
