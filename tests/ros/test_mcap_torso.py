"""The torso band in MCAP files: its Imu and MagneticField beside the arm's, from a torso dataset,
a torso recording and the stream's sink; a reading the sample lacks is left out (the gap)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imureach.data.dataset import Dataset
from imureach.data.meta import Participant
from imureach.record.plan import Prompt
from imureach.record.recording import RecordingHeader, RecordingWriter
from imureach.sim.config import TorsoConfig
from imureach.sim.simulator import simulate_dataset
from imureach.stream.sample import ImuSample
from imureach.stream.sinks import McapSink
from tests.conftest import small_config
from tests.ros.reading import read_back
from tests.ros.test_mcap_export import assert_imu_is, imu_values

pytest.importorskip("mcap_ros2")


def as_read(torso: np.ndarray) -> np.ndarray:
    """(N, 9) float32 torso readings as the file holds them: float64, the field in tesla."""
    want = torso.astype(np.float64)
    want[:, 6:] *= 1e-6
    return want


@pytest.fixture(scope="module")
def torso_episodes() -> Dataset:
    dataset = simulate_dataset(small_config(seed=3, torso=TorsoConfig(enabled=True)))
    return Dataset(dataset.meta.replace(splits={}), dataset.table.slice(0, 2 * dataset.meta.episode_length))


def test_a_torso_dataset_exports_the_torso_band(torso_episodes: Dataset, tmp_path: Path) -> None:
    from imureach.ros.export import export_dataset

    types, read = read_back(export_dataset(torso_episodes, tmp_path / "torso.mcap").path)
    assert types["/imureach/torso/imu"] == "sensor_msgs/msg/Imu"
    assert types["/imureach/torso/mag"] == "sensor_msgs/msg/MagneticField"
    assert {m.header.frame_id for _, m in read["/imureach/torso/imu"]} == {"torso_imu"}
    np.testing.assert_array_equal(imu_values(read, "torso"), as_read(torso_episodes.torso().reshape(-1, 9)))
    assert_imu_is(read, torso_episodes.imu().reshape(-1, 18))  # the arm's as from a two-band dataset


def test_the_sink_writes_the_torso_where_the_sample_has_it(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    values, torso = rng.normal(0, 1, (4, 18)).astype(np.float32), rng.normal(0, 1, (4, 9)).astype(np.float32)
    torso[2, 6:9] = np.nan  # its magnetometer's block missing from one frame
    sink = McapSink(tmp_path / "live.mcap")
    for k in range(4):
        sample = ImuSample(values=values[k], received_s=0.0, seq=k, torso=torso[k] if k else None)
        sink.publish_sample(sample, {"unix_time_s": 1.7e9 + k / 60, "wrist_m": None, "target_m": None})
    sink.close()
    _, read = read_back(tmp_path / "live.mcap")
    assert len(read["/imureach/wrist/imu"]) == 4 and len(read["/imureach/torso/imu"]) == 3
    assert len(read["/imureach/torso/mag"]) == 2  # none for the two-band sample, none for the missing block
    assert_imu_is(read, values)


def test_a_torso_recording_exports_the_torso_band(tmp_path: Path) -> None:
    from imureach.ros.export import export_folder

    header = RecordingHeader(participant=Participant("p1", 0.29, 0.285), protocol="framed", sample_rate_hz=60.0,
                             plan=(Prompt(0, 0, "A0"),), torso=True)
    rng = np.random.default_rng(2)
    values, torso = rng.normal(size=(90, 18)).astype(np.float32), rng.normal(size=(90, 9)).astype(np.float32)
    writer = RecordingWriter(tmp_path / "rec", header)
    for k in range(90):
        writer.append(values[k], 1.7e9 + k / 60, torso=None if 30 <= k < 40 else torso[k])  # the torso drops out
    writer.close()
    _, read = read_back(export_folder(tmp_path / "rec", tmp_path / "rec.mcap").path)
    assert_imu_is(read, values)
    np.testing.assert_array_equal(imu_values(read, "torso"), as_read(np.delete(torso, range(30, 40), axis=0)))
