"""A three-band set through every source: the simulated band with the torso over a real
pseudo-terminal, a replayed torso dataset, and the pipeline between them and the predictor; the
arm's readings stay those of the two-band set."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from imureach.cli import main
from imureach.data.dataset import read_dataset, write_dataset
from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint
from imureach.sim.band import DeviceConfig, SimulatedDevice
from imureach.sim.config import TorsoConfig
from imureach.sim.reaches import band_reaches, played_frames
from imureach.sim.simulator import simulate_dataset
from imureach.stream.pipeline import Pipeline
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.protocol.framed import TORSO_FRAME_BYTES
from imureach.stream.sample import ImuSample
from imureach.stream.sources import ReplayConfig, ReplaySource, SerialConfig, SerialSource
from tests.conftest import small_config
from tests.stream.test_pipeline import ListSource
from tests.stream.test_serial_path import FAST, collect, sent_values

pytest.importorskip("serial")


def sent_torso(reaches: int, rest_s: float, rate: float = FAST) -> np.ndarray:
    """(N, 9) the sternum band's readings the simulated band plays, rests and holds included."""
    rest, hold = round(rest_s * rate), round(DeviceConfig().hold_s * rate)
    return np.concatenate([played_frames(r.torso, rest, hold, last=n + 1 == reaches)
                           for n, r in zip(range(reaches), band_reaches(1000, torso=True))])


def test_the_simulated_band_sends_the_torso_over_the_serial_path(tmp_path: Path) -> None:
    config = DeviceConfig(protocol="framed", torso=True, reaches=2, rest_s=0.2, sample_rate_hz=FAST,
                          max_backlog_bytes=1 << 24)
    device = SimulatedDevice(config, link=tmp_path / "device", truth=tmp_path / "truth.jsonl")
    device.plug()
    source = SerialSource(SerialConfig(port=str(tmp_path / "device"), protocol="framed"))
    expected = sent_values(2, 0.2)
    runner = threading.Thread(target=device.run)
    try:
        items = iter(source)
        runner.start()
        samples = [i for i in collect(items, len(expected)) if isinstance(i, ImuSample)]
    finally:
        device.close()
        runner.join()
        source.close()
    assert [s.seq for s in samples] == list(range(len(expected)))
    # the arm's readings are the two-band set's, bit for bit; the torso's the simulation's, as float32
    np.testing.assert_array_equal(np.array([s.values for s in samples]), expected)
    np.testing.assert_array_equal(np.array([s.torso for s in samples]), sent_torso(2, 0.2).astype(np.float32))
    counters = source.decoder.counters
    assert counters["torso_samples"] == len(expected) and counters["torso_missing"] == 0
    assert counters["bytes_skipped"] == 0 and source.decoder.blocks == 0x1FF  # all nine blocks, every frame
    truth = [json.loads(line) for line in (tmp_path / "truth.jsonl").read_text().splitlines()]
    first = next(band_reaches(1000, torso=True))
    np.testing.assert_allclose(truth[0]["torso_quat_first"], first.torso_quat[0], atol=1e-6)
    np.testing.assert_allclose(truth[0]["torso_quat_last"], first.torso_quat[-1], atol=1e-6)


def test_without_the_torso_the_truth_file_is_the_two_band_one(tmp_path: Path) -> None:
    record = {}
    device = SimulatedDevice(DeviceConfig(protocol="framed", reaches=1, wait_for_reader=False, rest_s=0.0,
                                          hold_s=0.0, sample_rate_hz=1e6))
    device.run(on_reach=record.update)
    assert not any(key.startswith("torso") for key in record)
    assert device.counters["bytes_unplugged"] == device.counters["samples_sent"] * 84  # two-band frames


def test_a_three_band_band_sends_121_bytes_a_sample() -> None:
    device = SimulatedDevice(DeviceConfig(protocol="framed", torso=True, reaches=1, wait_for_reader=False,
                                          rest_s=0.0, hold_s=0.0, sample_rate_hz=1e6))
    device.run()
    assert device.counters["bytes_unplugged"] == device.counters["samples_sent"] * TORSO_FRAME_BYTES


def test_the_legacy_protocol_refuses_the_torso_band(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(InputError, match="use --protocol framed with --torso"):
        DeviceConfig(protocol="legacy", torso=True)
    assert main(["device", "simulate", "--torso", "--link", str(tmp_path / "device")]) == 2
    assert "the torso band needs the framed protocol" in capsys.readouterr().err
    assert not (tmp_path / "device").exists()  # refused before the band is plugged in


def test_the_torso_band_leaves_the_arm_reaches_as_they_were() -> None:
    for two, three in zip(band_reaches(5, plan=("A0", "G5")), band_reaches(5, plan=("A0", "G5"), torso=True)):
        np.testing.assert_array_equal(two.imu, three.imu)
        np.testing.assert_array_equal(two.markers_m, three.markers_m)
        assert two.torso is None and three.torso.shape == (len(three.imu), 9) and three.torso.dtype == np.float32
        np.testing.assert_allclose(np.linalg.norm(three.torso_quat, axis=1), 1.0, atol=1e-5)


@pytest.fixture(scope="module")
def torso_dataset_dir(tmp_path_factory) -> Path:
    config = small_config(seed=11, torso=TorsoConfig(enabled=True))
    path = tmp_path_factory.mktemp("datasets") / "torso"
    write_dataset(simulate_dataset(config), path)
    return path


def test_a_replayed_torso_dataset_gives_every_sample_its_torso(torso_dataset_dir: Path) -> None:
    dataset = read_dataset(torso_dataset_dir)
    source = ReplaySource(ReplayConfig(dataset=torso_dataset_dir, episodes=3))
    samples = [i for i in source if isinstance(i, ImuSample)]
    frames = 3 * dataset.meta.episode_length
    assert len(samples) == frames
    np.testing.assert_array_equal(np.array([s.torso for s in samples]), dataset.torso("test")[:3].reshape(frames, 9))
    np.testing.assert_array_equal(np.array([s.values for s in samples]), dataset.imu("test")[:3].reshape(frames, 18))


def test_a_replayed_two_band_dataset_gives_no_torso(small_dataset_dir: Path) -> None:
    source = ReplaySource(ReplayConfig(dataset=small_dataset_dir, episodes=1))
    assert all(i.torso is None for i in source if isinstance(i, ImuSample))


def test_the_pipeline_hands_the_torso_to_the_predictor(tiny_wrist: Checkpoint) -> None:
    """Also the sample it rebuilds after an unusable one (to carry the gap)."""
    rng = np.random.default_rng(0)
    values, torso = rng.normal(0, 1, (12, 18)).astype(np.float32), rng.normal(0, 1, (12, 9)).astype(np.float32)
    values[5] = np.nan  # unusable: the next sample carries the gap
    samples = [ImuSample(values=v, received_s=time.perf_counter(), seq=k, torso=t)
               for k, (v, t) in enumerate(zip(values, torso))]
    predictor = StreamingPredictor(tiny_wrist, PredictorConfig(onset="none"))
    seen, step = [], predictor.step
    predictor.step = lambda sample: seen.append(sample) or step(sample)
    Pipeline(ListSource(samples), predictor, []).run()
    assert [s.seq for s in seen] == [k for k in range(12) if k != 5] and seen[5].lost_before == 1
    np.testing.assert_array_equal(np.array([s.torso for s in seen]), np.delete(torso, 5, axis=0))
