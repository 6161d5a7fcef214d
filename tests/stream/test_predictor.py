"""The streaming predictor: equal to batch inference, sample by sample; gaps; onset; runtimes."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

from imureach.data.dataset import Dataset
from imureach.data.schema import IMU_CHANNELS
from imureach.models.checkpoint import Checkpoint, CheckpointError, load_checkpoint
from imureach.models.export import ONNX_FILE, export_onnx
from imureach.models.inference import predict_targets, predict_wrist
from imureach.stream.predictor import PredictorConfig, StreamError, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.train.data import episode_arrays

REPLAY = PredictorConfig(onset="none")


@pytest.fixture(scope="module")
def test_imu(written_dataset: Dataset) -> np.ndarray:
    return episode_arrays(written_dataset, "test").imu[:3]


@pytest.fixture(scope="module")
def exported_target(saved_target_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Checkpoint:
    folder = tmp_path_factory.mktemp("exported") / "target"
    shutil.copytree(saved_target_dir, folder)
    export_onnx(load_checkpoint(folder))
    return load_checkpoint(folder)


def stream_episode(predictor: StreamingPredictor, imu: np.ndarray, lost: dict[int, int] | None = None):
    predictor.reset()
    lost = lost or {}
    return [predictor.step(ImuSample(values=imu[t], received_s=float(t), lost_before=lost.get(t, 0)))
            for t in range(len(imu)) if t not in lost.get("dropped", ())]


def test_streaming_equals_batch(tiny_target: Checkpoint, test_imu: np.ndarray) -> None:
    predictor = StreamingPredictor(tiny_target, REPLAY)
    window = tiny_target.model.config.window
    batch_targets, batch_wrist = predict_targets(tiny_target, test_imu), predict_wrist(tiny_target.wrist, test_imu)
    for episode in range(len(test_imu)):
        predictions = stream_episode(predictor, test_imu[episode])
        assert [p.target_m is None for p in predictions] == [t < window - 1 for t in range(len(predictions))]
        streamed = np.array([p.target_m for p in predictions[window - 1:]])
        wrist = np.array([p.wrist_m for p in predictions])
        np.testing.assert_allclose(streamed, batch_targets[episode, window - 1:], atol=1e-6)  # 1e-3 mm
        np.testing.assert_allclose(wrist, batch_wrist[episode], atol=1e-6)
        assert [p.reach_samples for p in predictions] == list(range(1, len(predictions) + 1))


def test_onnx_runtime_matches_torch(exported_target: Checkpoint, test_imu: np.ndarray) -> None:
    torch_run = StreamingPredictor(exported_target, REPLAY)
    onnx_run = StreamingPredictor(exported_target, dataclasses.replace(REPLAY, runtime="onnx"))
    for a, b in zip(stream_episode(torch_run, test_imu[0]), stream_episode(onnx_run, test_imu[0])):
        np.testing.assert_allclose(a.wrist_m, b.wrist_m, atol=1e-5)
        if a.target_m is not None:
            np.testing.assert_allclose(a.target_m, b.target_m, atol=1e-5)  # 0.01 mm


def test_onnx_runtime_refuses_missing_and_stale_exports(saved_target_dir: Path, exported_target: Checkpoint,
                                                        tmp_path: Path) -> None:
    onnx = dataclasses.replace(REPLAY, runtime="onnx")
    with pytest.raises(CheckpointError, match=r"model.onnx: missing; export the model first with `imureach export "):
        StreamingPredictor(load_checkpoint(saved_target_dir), onnx)
    stale = tmp_path / "stale"
    shutil.copytree(saved_target_dir, stale)
    shutil.copy(Path(exported_target.wrist.path) / ONNX_FILE, stale / ONNX_FILE)  # the wrist model's export
    shutil.copy(Path(exported_target.wrist.path) / ONNX_FILE, stale / "wrist" / ONNX_FILE)
    with pytest.raises(CheckpointError, match="exported from other weights than"):
        StreamingPredictor(load_checkpoint(stale), onnx)


def test_short_gap_is_interpolated_long_gap_restarts_the_reach(tiny_target: Checkpoint, test_imu: np.ndarray) -> None:
    predictor = StreamingPredictor(tiny_target, REPLAY)
    window = tiny_target.model.config.window
    episode = test_imu[0]
    # frames 20 and 21 lost: the sample at 22 says so, the predictor fills them in
    short = stream_episode(predictor, episode, {22: 2, "dropped": (20, 21)})
    assert short[20].flags == {"gap", "filled"} and short[20].reach_samples == 23
    assert short[20].target_m is not None
    long = stream_episode(predictor, episode, {30: 5, "dropped": (25, 26, 27, 28, 29)})
    restarted = long[25]
    assert restarted.flags == {"gap"} and restarted.reach_samples == 1 and restarted.target_m is None
    assert long[25 + window - 1].target_m is not None


def test_onset_detection_starts_the_reach_before_the_motion(tiny_target: Checkpoint, written_dataset: Dataset) -> None:
    predictor = StreamingPredictor(tiny_target, PredictorConfig())
    imu = episode_arrays(written_dataset, "test").imu
    onset_s = written_dataset.frames(("onset_s",), "test")[:, 0, 0]
    rest = 60  # a second of rest (the episode's first sample, held) before the episode
    for episode in range(6):
        onset_frame = int(np.ceil(onset_s[episode] * tiny_target.sample_rate_hz))
        predictions = stream_episode(predictor, np.concatenate([np.repeat(imu[episode, :1], rest, 0), imu[episode]]))
        onsets = [t - rest for t, p in enumerate(predictions) if "onset" in p.flags]
        assert len(onsets) == 1
        assert onset_frame <= onsets[0] <= onset_frame + 12  # confirmed within 0.2 s of the true onset
        reach_start = onsets[0] - predictions[onsets[0] + rest].reach_samples + 1
        assert abs(reach_start - (onset_frame - 18)) <= 12  # pre_onset_s = 0.3 s before it


def test_refuses_a_stream_without_the_models_channels(tiny_target: Checkpoint) -> None:
    predictor = StreamingPredictor(tiny_target, REPLAY)
    wrist_only = tuple(c for c in IMU_CHANNELS if c.startswith("wrist"))
    missing = [c for c in predictor.channels if c not in wrist_only]
    assert missing
    with pytest.raises(StreamError) as error:
        predictor.check_stream(wrist_only, 60.0, "serial:/dev/ttyACM0")
    assert str(error.value) == (f"the model reads channels {missing} that serial:/dev/ttyACM0 does not send; "
                                "use a model trained on a feature set the device provides "
                                "(`imureach train ... --feature-set`)")
    with pytest.raises(StreamError, match="the model was trained at 60 Hz, the stream runs at 100 Hz"):
        predictor.check_stream(IMU_CHANNELS, 100.0)


def test_warming_the_models_changes_no_prediction(tiny_target: Checkpoint, test_imu: np.ndarray) -> None:
    plain, warmed = StreamingPredictor(tiny_target, REPLAY), StreamingPredictor(tiny_target, REPLAY)
    warmed.warm()  # before any sample: nothing to warm, nothing happens
    for t, values in enumerate(test_imu[0]):
        a = plain.step(ImuSample(values, float(t)))
        warmed.warm()
        b = warmed.step(ImuSample(values, float(t)))
        warmed.warm()
        assert (a.target_m is None) == (b.target_m is None) and a.reach_samples == b.reach_samples
        np.testing.assert_array_equal(a.wrist_m, b.wrist_m)
        if a.target_m is not None:
            np.testing.assert_array_equal(a.target_m, b.target_m)


def test_the_target_is_held_after_the_trained_episode_length(tiny_target: Checkpoint, test_imu: np.ndarray) -> None:
    predictor = StreamingPredictor(tiny_target, dataclasses.replace(REPLAY, hold_after_s=1.0))
    episode = np.concatenate([test_imu[0], test_imu[1]])  # a reach that runs on past 1 s
    predictions = stream_episode(predictor, episode)
    assert all("held" not in p.flags for p in predictions[:60])
    assert all("held" in p.flags for p in predictions[60:])
    for p in predictions[60:]:
        np.testing.assert_array_equal(p.target_m, predictions[59].target_m)
    unheld = stream_episode(StreamingPredictor(tiny_target, dataclasses.replace(REPLAY, hold_after_s=None)), episode)
    assert not np.allclose(unheld[-1].target_m, predictions[-1].target_m)


def test_a_stream_joined_mid_reach_finds_every_later_reach(tiny_target: Checkpoint, test_imu: np.ndarray,
                                                          written_dataset: Dataset) -> None:
    """The first sample is mid-motion: it must not be taken for the resting offset."""
    onset_s = written_dataset.frames(("onset_s",), "test")[:3, 0, 0]
    rest = 60
    pieces, onsets = [test_imu[0, 40:]], []  # joined 0.67 s into a reach
    for episode in (1, 2):
        pieces.append(np.repeat(test_imu[episode, :1], rest, axis=0))
        onsets.append(sum(len(p) for p in pieces) + int(np.ceil(onset_s[episode] * 60)))
        pieces.append(test_imu[episode])
    predictor = StreamingPredictor(tiny_target, PredictorConfig())
    predictions = stream_episode(predictor, np.concatenate(pieces))
    detected = [t for t, p in enumerate(predictions) if "onset" in p.flags]
    assert len(detected) == 2
    for found, true in zip(detected, onsets):
        assert true <= found <= true + 12


@pytest.mark.hostile("non-finite model output")
def test_nonfinite_predictions_are_counted_and_never_published(tiny_target: Checkpoint, test_imu: np.ndarray) -> None:
    import copy
    import io
    import json
    from collections import Counter

    import torch

    from imureach.stream.pipeline import Pipeline
    from imureach.stream.sinks import JsonLinesSink

    poisoned = copy.copy(tiny_target)
    poisoned.model = copy.deepcopy(tiny_target.model)
    with torch.no_grad():
        poisoned.model.head[-1].bias[1] = float("nan")  # as weights from a diverged run would
    predictor = StreamingPredictor(poisoned, REPLAY)
    window, samples = tiny_target.model.config.window, len(test_imu[0])
    predictions = stream_episode(predictor, test_imu[0])
    assert all(p.target_m is None for p in predictions)
    assert all(p.wrist_m is not None and np.isfinite(p.wrist_m).all() for p in predictions)  # the wrist model is sound
    assert [("nonfinite" in p.flags) for p in predictions] == [t >= window - 1 for t in range(samples)]
    assert predictor.counters["nonfinite_predictions"] == samples - window + 1

    class Source:
        channels, sample_rate_hz, description, counters = IMU_CHANNELS, 60.0, "memory", Counter()

        def __iter__(self):
            return iter(ImuSample(values=v, received_s=0.0) for v in test_imu[0])

    out = io.StringIO()
    counters = Pipeline(Source(), StreamingPredictor(poisoned, REPLAY), [JsonLinesSink(stream=out)]).run()
    assert counters["nonfinite_predictions"] == samples - window + 1
    strict = [json.loads(line, parse_constant=lambda name: pytest.fail(f"{name} published"))
              for line in out.getvalue().splitlines()]
    assert len(strict) == samples and all(m["target_m"] is None for m in strict)
