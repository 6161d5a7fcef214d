"""A wrist model in the mount's frames: the stream learns the donning's mount as the batch fits it,
and predicts what the batch predicts with the mount it holds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from imureach.data.dataset import Dataset
from imureach.errors import InputError
from imureach.features.device import quiet_mask
from imureach.features.mount import MIN_POSES, Mount, canonical, fit_mount, relative_rotations
from imureach.models.armvec import ArmVecModelConfig
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.models.export import export_onnx
from imureach.models.inference import mount_device, predict_wrist
from imureach.models.registry import predict
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.train.data import episode_arrays

REPLAY = PredictorConfig(onset="none")


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(a @ b), -1.0, 1.0))))


@pytest.fixture(scope="module")
def exported(tiny_mount_armvec: Checkpoint, tmp_path_factory: pytest.TempPathFactory) -> Checkpoint:
    folder = save_checkpoint(tiny_mount_armvec, tmp_path_factory.mktemp("mount") / "armvec")
    export_onnx(load_checkpoint(folder))
    return load_checkpoint(folder)


def test_the_checkpoint_keeps_the_device_and_its_fits(tiny_mount_armvec: Checkpoint, exported: Checkpoint) -> None:
    np.testing.assert_allclose(mount_device(exported.model).to_vector(),
                               mount_device(tiny_mount_armvec.model).to_vector(), rtol=1e-6)
    assert tiny_mount_armvec.metrics["mount"]["fitted"] == tiny_mount_armvec.metrics["mount"]["donnings"] == 2


@pytest.mark.parametrize("runtime", ["torch", "onnx"])
def test_the_stream_learns_the_mount_and_predicts_what_the_batch_does(
        exported: Checkpoint, written_dataset: Dataset, runtime: str) -> None:
    test = episode_arrays(written_dataset, "test")
    imu = test.imu[:12]
    predictor = StreamingPredictor(exported, dataclasses.replace(REPLAY, runtime=runtime))
    device = mount_device(exported.model)
    nominal = torch.from_numpy(canonical(device.correct(imu[0]), Mount()).astype(np.float32))
    with torch.no_grad():
        expected_first = exported.model.predict(nominal).numpy()
    streamed = []
    for episode in imu:
        predictor.reset()  # a new reach, the same donning: the mount is kept
        streamed.append([predictor.step(ImuSample(values=v, received_s=0.0)).wrist_m for v in episode])
    streamed = np.array(streamed)
    first_fit = next(k for k in range(len(imu) * imu.shape[1]) if _poses_by(predictor, imu, k) >= MIN_POSES)
    # before its first MIN_POSES poses at rest the stream reads the bands by the nominal mount
    np.testing.assert_allclose(streamed[0, :min(first_fit, imu.shape[1])], expected_first[:first_fit], atol=1e-5)
    # the mount it holds is the batch fit over the poses it had at its last refit (every 30 poses)
    samples = imu.reshape(-1, 18)
    poses = relative_rotations(device.correct(samples)[quiet_mask(samples)])
    assert predictor.mount.fitted and len(poses) - 30 < predictor.mount.poses <= len(poses)
    same = fit_mount(poses[:predictor.mount.poses])
    assert _angle_deg(predictor.mount.hinge, same.hinge) < 0.05
    assert _angle_deg(predictor.mount.forearm, same.forearm) < 0.05
    batch = predict_wrist(exported, imu)  # the episodes are one donning, every pose at rest in the fit
    # m: the last reach within 3 mm; at its end, with all but the last refit's poses seen, within 0.5 mm
    assert np.abs(streamed[-1] - batch[-1]).max() < 0.003
    assert np.abs(streamed[-1, -1] - batch[-1, -1]).max() < 0.0005


def test_the_pipeline_refits_after_publishing_and_predicts_what_direct_steps_do(
        exported: Checkpoint, written_dataset: Dataset) -> None:
    """The refit a sample makes due waits until its prediction is published (off its latency); the
    next sample is read by the refitted mount, as a caller that only steps has it."""
    from collections import Counter

    from imureach.data.schema import IMU_CHANNELS
    from imureach.stream.pipeline import Pipeline

    samples = [ImuSample(values=v, received_s=0.0) for v in episode_arrays(written_dataset, "test").imu[:6]
               .reshape(-1, 18)]
    predictor = StreamingPredictor(exported, REPLAY)

    class Source:
        channels, sample_rate_hz, description, counters = IMU_CHANNELS, 60.0, "the test list", Counter()

        def __iter__(self):
            return iter(samples)

    class Sink:
        counters: Counter = Counter()
        published: list[tuple[list[float], bool]] = []

        def publish(self, message: dict) -> None:
            self.published.append((message["wrist_m"], predictor._mount.refit_due))

        def publish_counters(self, counters) -> None:
            pass

    Pipeline(Source(), predictor, [Sink()]).run()
    direct = StreamingPredictor(exported, REPLAY)
    stepped = [direct.step(sample).wrist_m for sample in samples]
    due = [was_due for _, was_due in Sink.published]
    assert sum(due) >= 2 and not predictor._mount.refit_due  # refits were pending at publication, none left
    # equal to the message's rounding (a micrometre)
    np.testing.assert_allclose(np.array([w for w, _ in Sink.published]), np.array(stepped), rtol=0, atol=6e-7)
    assert predictor.mount.fitted and predictor.mount.poses == direct.mount.poses
    np.testing.assert_array_equal(predictor.mount.hinge, direct.mount.hinge)
    np.testing.assert_array_equal(predictor.mount.forearm, direct.mount.forearm)


def _poses_by(predictor: StreamingPredictor, imu: np.ndarray, k: int) -> int:
    """Quiet samples among the stream's first k + 1 (the poses the tracker has added by then)."""
    return int(quiet_mask(imu.reshape(-1, 18)[:k + 1]).sum())


def test_batch_predictions_fit_each_donning_on_its_own(exported: Checkpoint, written_dataset: Dataset) -> None:
    train = episode_arrays(written_dataset, "train")
    together = predict(exported, train.imu, session=train.donnings)
    for donning in np.unique(train.donnings):
        mine = train.donnings == donning
        np.testing.assert_allclose(together[mine], predict(exported, train.imu[mine]), atol=1e-6)
    assert np.abs(predict(exported, train.imu) - together).max() > 1e-3  # one fit over both donnings differs


def test_the_mount_frame_needs_every_channel() -> None:
    with pytest.raises(InputError) as error:
        ArmVecModelConfig(feature_set="accel", mount_frame=True)
    assert str(error.value) == ("armvec model: the mount frame is fitted from all three sensors of both bands; use "
                                "feature_set 'all' (got 'accel') or drop mount_frame")


def test_a_replay_learns_each_donnings_mount_afresh(exported: Checkpoint, small_dataset_dir) -> None:
    """A replayed dataset's sessions are donnings: at each change the stream learns the mount anew
    (the poses of two donnings together agree on no mount) and ends on the last donning's own fit."""
    from imureach.data.dataset import read_dataset
    from imureach.stream.pipeline import Pipeline
    from imureach.stream.sources import ReplayConfig, ReplaySource

    train = episode_arrays(read_dataset(small_dataset_dir), "train")
    assert len(np.unique(train.donnings)) == 2
    predictor = StreamingPredictor(exported, REPLAY)
    counters = Pipeline(ReplaySource(ReplayConfig(dataset=small_dataset_dir, split="train")), predictor, []).run()
    changes = int((train.donnings[1:] != train.donnings[:-1]).sum())
    assert counters["new_donnings"] == changes >= 1 and counters["mount_refused"] == 0
    since_change = train.imu[len(train.imu) - np.argmax(train.donnings[::-1] != train.donnings[-1]):]
    samples = since_change.reshape(-1, 18)
    poses = relative_rotations(mount_device(exported.model).correct(samples)[quiet_mask(samples)])
    # the last donning's poses alone, as at its last refit (every 30 poses)
    assert predictor.mount.fitted and len(poses) - 30 < predictor.mount.poses <= len(poses)
    same = fit_mount(poses[:predictor.mount.poses])
    assert _angle_deg(predictor.mount.hinge, same.hinge) < 0.05
    assert _angle_deg(predictor.mount.forearm, same.forearm) < 0.05
