"""Writing and reading dataset folders: round trip, reproducible bytes, atomicity, content hash."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import polars as pl
import pyarrow.parquet as pq
import pytest

import imureach.data.dataset as dataset_module
from imureach.data.dataset import (
    Dataset,
    DatasetError,
    file_hash,
    read_dataset,
    write_dataset,
)
from imureach.data.schema import (
    COLUMNS,
    FRAMES_FILE,
    IMU_CHANNELS,
    META_FILE,
    TORSO_COLUMNS,
    TWO_BAND_SCHEMA_VERSION,
    UNITS,
)
from imureach.sim.simulator import Simulation, simulate_dataset
from tests.conftest import small_config

ALL_COLUMNS = [spec.name for spec in COLUMNS if spec.name not in TORSO_COLUMNS]  # a two-band campaign's
XYZ = ("x", "y", "z")


@pytest.fixture(scope="module")
def read_back(small_dataset_dir: Path) -> Dataset:
    return read_dataset(small_dataset_dir)


@pytest.fixture(scope="module")
def other_seed_dataset() -> Dataset:
    return simulate_dataset(small_config(seed=8))


def _xyz(prefix: str) -> list[str]:
    return [f"{prefix}_{a}" for a in XYZ]


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# --- round trip -------------------------------------------------------------------------------


def test_round_trip_table_equal(small_dataset: Dataset, read_back: Dataset) -> None:
    assert read_back.table.column_names == small_dataset.table.column_names == ALL_COLUMNS
    assert read_back.table.schema.equals(small_dataset.table.schema)
    assert read_back.table.equals(small_dataset.table)


def test_round_trip_meta_equal_apart_from_hash(
    small_dataset: Dataset, read_back: Dataset, small_dataset_dir: Path
) -> None:
    assert small_dataset.meta.content_hash == ""
    assert read_back.meta.content_hash == file_hash(small_dataset_dir / FRAMES_FILE)
    assert re.fullmatch(r"sha256:[0-9a-f]{64}", read_back.meta.content_hash)
    assert read_back.meta == small_dataset.meta.replace(content_hash=read_back.meta.content_hash)


def test_write_returns_meta_as_written(small_dataset: Dataset, tmp_path: Path) -> None:
    written = write_dataset(small_dataset, tmp_path / "ds")
    assert written.content_hash == file_hash(tmp_path / "ds" / FRAMES_FILE)
    assert read_dataset(tmp_path / "ds").meta == written
    # The in-memory dataset is not changed by writing.
    assert small_dataset.meta.content_hash == ""


def test_frames_shapes(read_back: Dataset, small_sim: Simulation) -> None:
    n_episodes, length = small_sim.timestamps_s.shape
    assert read_back.n_episodes == n_episodes == 126
    assert read_back.meta.episode_length == length == 120
    assert read_back.frames(IMU_CHANNELS).shape == (126, 120, 18)
    assert read_back.frames(["timestamp"], split="train").shape == (84, 120, 1)
    assert read_back.frames(["timestamp"], split="test").shape == (42, 120, 1)


def test_frames_values_match_simulation(read_back: Dataset, small_sim: Simulation) -> None:
    for marker in ("shoulder", "elbow", "wrist"):
        np.testing.assert_array_equal(
            read_back.frames(_xyz(marker)), small_sim.markers[marker].astype(np.float32)
        )
    for key, values in small_sim.imu.items():  # "wrist_gyro", ..., "upper_arm_mag"
        np.testing.assert_array_equal(read_back.frames(_xyz(key)), values.astype(np.float32))
    # The 18 channels come back in the documented block order.
    imu = read_back.frames(IMU_CHANNELS)
    expected = np.concatenate(
        [small_sim.imu[f"{band}_{sensor}"] for band in ("wrist", "upper_arm") for sensor in ("gyro", "accel", "mag")],
        axis=-1,
    ).astype(np.float32)
    np.testing.assert_array_equal(imu, expected)
    # Timestamps are float64 and exact.
    np.testing.assert_array_equal(read_back.frames(["timestamp"])[..., 0], small_sim.timestamps_s)
    np.testing.assert_array_equal(
        read_back.frames(["frame_index"])[..., 0], np.broadcast_to(np.arange(120), (126, 120))
    )
    # Per-episode targets are repeated over every frame.
    targets = read_back.frames(list(f"target_{a}" for a in XYZ))
    np.testing.assert_array_equal(
        targets, np.broadcast_to(small_sim.plan.target.astype(np.float32)[:, None], targets.shape)
    )


def test_frames_of_one_split_select_its_episodes(read_back: Dataset, small_sim: Simulation) -> None:
    for split in ("train", "test"):
        chosen = small_sim.episodes.split == split
        np.testing.assert_array_equal(
            read_back.frames(_xyz("wrist"), split=split), small_sim.markers["wrist"][chosen].astype(np.float32)
        )
        np.testing.assert_array_equal(
            read_back.frames(["timestamp"], split=split)[..., 0], small_sim.timestamps_s[chosen]
        )


def test_frames_unknown_split(read_back: Dataset) -> None:
    with pytest.raises(ValueError, match=re.escape("split 'val' not in dataset (have ['test', 'train'])")):
        read_back.frames(["timestamp"], split="val")


def test_episodes_match_simulation(read_back: Dataset, small_sim: Simulation) -> None:
    episodes = read_back.episodes()
    assert len(episodes) == 126
    np.testing.assert_array_equal(episodes.episode_index, np.arange(126))
    np.testing.assert_array_equal(episodes.split, small_sim.episodes.split.astype(str))
    np.testing.assert_array_equal(episodes.session, small_sim.episodes.session)
    np.testing.assert_array_equal(episodes.target_cell, small_sim.episodes.cell.astype(str))
    assert set(episodes.participant) == {"p1"}
    # Every cell is reached train_per_cell + test_per_cell times.
    cells, counts = np.unique(episodes.target_cell, return_counts=True)
    assert list(cells) == sorted(read_back.meta.board.cell_names()) and set(counts) == {3}


def test_episodes_of_one_split(read_back: Dataset, small_sim: Simulation) -> None:
    test = read_back.episodes(split="test")
    chosen = small_sim.episodes.split == "test"
    assert len(test) == 42 == read_back.meta.splits["test"]
    assert set(test.split) == {"test"}
    np.testing.assert_array_equal(test.episode_index, np.flatnonzero(chosen))
    np.testing.assert_array_equal(test.session, small_sim.episodes.session[chosen])
    # Train and test sessions are disjoint.
    assert not set(test.session) & set(read_back.episodes(split="train").session)


# --- reproducible bytes -----------------------------------------------------------------------


def test_same_seed_gives_identical_bytes(small_dataset_dir: Path, small_dataset: Dataset, tmp_path: Path) -> None:
    write_dataset(simulate_dataset(small_config()), tmp_path / "a")  # simulated afresh
    write_dataset(small_dataset, tmp_path / "b")
    for name in (FRAMES_FILE, META_FILE):
        reference = (small_dataset_dir / name).read_bytes()
        assert (tmp_path / "a" / name).read_bytes() == reference
        assert (tmp_path / "b" / name).read_bytes() == reference


def test_different_seed_gives_different_bytes(
    small_dataset_dir: Path, other_seed_dataset: Dataset, tmp_path: Path
) -> None:
    meta = write_dataset(other_seed_dataset, tmp_path / "seed8")
    for name in (FRAMES_FILE, META_FILE):
        assert (tmp_path / "seed8" / name).read_bytes() != (small_dataset_dir / name).read_bytes()
    assert meta.content_hash != read_dataset(small_dataset_dir).meta.content_hash
    assert json.loads((tmp_path / "seed8" / META_FILE).read_text())["source"]["seed"] == 8


# --- other readers ----------------------------------------------------------------------------


def test_pandas_reads_episodes_parquet(small_dataset_dir: Path, small_sim: Simulation) -> None:
    frame = pd.read_parquet(small_dataset_dir / FRAMES_FILE)
    assert list(frame.columns) == ALL_COLUMNS
    assert len(frame) == 126 * 120
    assert frame["episode_index"].dtype == np.int64
    assert frame["frame_index"].dtype == np.int32
    assert frame["timestamp"].dtype == np.float64
    assert frame["wrist_gyro_x"].dtype == np.float32
    assert set(frame["split"]) == {"train", "test"}
    np.testing.assert_array_equal(frame["episode_index"].to_numpy(), np.repeat(np.arange(126), 120))
    np.testing.assert_array_equal(
        frame["wrist_z"].to_numpy(), small_sim.markers["wrist"][..., 2].astype(np.float32).ravel()
    )


def test_polars_reads_episodes_parquet(small_dataset_dir: Path, small_sim: Simulation) -> None:
    frame = pl.read_parquet(small_dataset_dir / FRAMES_FILE)
    assert frame.columns == ALL_COLUMNS
    assert frame.height == 126 * 120
    assert frame.schema["episode_index"] == pl.Int64
    assert frame.schema["session"] == pl.Int32
    assert frame.schema["upper_arm_mag_z"] == pl.Float32
    assert frame.schema["target_cell"] == pl.String
    cells = pl.col("target_cell").n_unique().alias("cells")
    per_episode = frame.group_by("episode_index").agg(pl.len().alias("n"), cells)
    assert per_episode.height == 126
    assert set(per_episode["n"]) == {120} and set(per_episode["cells"]) == {1}
    np.testing.assert_array_equal(frame["timestamp"].to_numpy(), small_sim.timestamps_s.ravel())


def test_dataset_json_documented_keys(small_dataset_dir: Path) -> None:
    data = json.loads((small_dataset_dir / META_FILE).read_text())
    assert data["schema_version"] == TWO_BAND_SCHEMA_VERSION == 1
    assert data["format"] == "imureach.dataset"
    assert data["sample_rate_hz"] == 60.0
    assert data["episode_length"] == 120
    assert data["units"] == UNITS
    assert data["board"] == {"columns": 7, "rows": 6, "cell_size_m": 0.1, "centre_height_m": 1.2}
    assert data["gravity_m_s2"] == [0.0, 0.0, -9.80665]
    assert len(data["magnetic_field_uT"]) == 3
    assert 40.0 < float(np.linalg.norm(data["magnetic_field_uT"])) < 50.0  # the default 45 uT
    assert [p["name"] for p in data["participants"]] == ["p1"]
    assert data["participants"][0]["upper_arm_m"] == 0.29
    assert data["source"]["seed"] == 7
    assert data["source"]["kind"] == "simulator"
    assert data["splits"] == {"train": 84, "test": 42}
    assert data["channels"] == list(IMU_CHANNELS)
    assert data["content_hash"] == file_hash(small_dataset_dir / FRAMES_FILE)


# --- atomic writes ----------------------------------------------------------------------------


def _fail_midway(dataset: Dataset, folder: Path):
    (folder / FRAMES_FILE).write_bytes(b"PAR1 half a file")
    raise OSError("disk full")


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_failed_write_leaves_nothing(small_dataset: Dataset, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(dataset_module, "_write_files", _fail_midway)
    with pytest.raises(OSError, match="disk full"):
        write_dataset(small_dataset, tmp_path / "ds")
    assert not (tmp_path / "ds").exists()
    assert _listing(tmp_path) == []  # no .ds.tmp-* either


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_failed_parquet_write_leaves_nothing(small_dataset: Dataset, tmp_path: Path, monkeypatch) -> None:
    real_write = pq.write_table

    def write_then_fail(table, where, **options):
        real_write(table.slice(0, 100), where, **options)
        raise KeyboardInterrupt  # interrupted while writing

    monkeypatch.setattr(pq, "write_table", write_then_fail)
    with pytest.raises(KeyboardInterrupt):
        write_dataset(small_dataset, tmp_path / "nested" / "ds")
    assert not (tmp_path / "nested" / "ds").exists()
    assert not [n for n in _listing(tmp_path / "nested") if n.startswith(".ds.tmp-")]
    assert _listing(tmp_path / "nested") == []


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_failed_overwrite_keeps_old_dataset(
    small_dataset: Dataset, small_dataset_dir: Path, tmp_path: Path, monkeypatch
) -> None:
    target = tmp_path / "ds"
    shutil.copytree(small_dataset_dir, target)
    monkeypatch.setattr(dataset_module, "_write_files", _fail_midway)
    with pytest.raises(OSError, match="disk full"):
        write_dataset(small_dataset, target, overwrite=True)
    assert _listing(tmp_path) == ["ds"]
    for name in (FRAMES_FILE, META_FILE):
        assert (target / name).read_bytes() == (small_dataset_dir / name).read_bytes()


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_existing_folder_without_overwrite(small_dataset: Dataset, tmp_path: Path) -> None:
    target = tmp_path / "ds"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    message = f"{target}: already exists; choose another folder, or pass --overwrite to replace it"
    with pytest.raises(DatasetError, match=re.escape(message)) as info:
        write_dataset(small_dataset, target)
    assert str(info.value) == message
    assert _listing(target) == ["keep.txt"] and (target / "keep.txt").read_text() == "mine"
    assert _listing(tmp_path) == ["ds"]


def test_overwrite_replaces_folder(
    small_dataset: Dataset, other_seed_dataset: Dataset, tmp_path: Path
) -> None:
    target = tmp_path / "ds"
    write_dataset(small_dataset, target)
    (target / "stale.txt").write_text("left from before")
    meta = write_dataset(other_seed_dataset, target, overwrite=True)
    assert _listing(tmp_path) == ["ds"]  # no .ds.old-* or .ds.tmp-*
    assert _listing(target) == sorted([FRAMES_FILE, META_FILE])
    reread = read_dataset(target)
    assert reread.meta == meta and reread.meta.source["seed"] == 8
    assert reread.table.equals(other_seed_dataset.table)


# --- content hash -----------------------------------------------------------------------------


@pytest.mark.hostile("damaged dataset")
def test_modified_parquet_fails_hash_check(small_dataset_dir: Path, tmp_path: Path) -> None:
    target = tmp_path / "ds"
    shutil.copytree(small_dataset_dir, target)
    frames_path = target / FRAMES_FILE
    table = pq.read_table(frames_path)
    pq.write_table(table.slice(0, table.num_rows - 120), frames_path)  # drop the last episode
    message = (
        f"{frames_path}: content hash differs from dataset.json (the file changed after it was "
        "written); restore it, or re-create the dataset so dataset.json describes it"
    )
    with pytest.raises(DatasetError, match=re.escape(message)) as info:
        read_dataset(target)
    assert str(info.value) == message


def test_hash_check_can_be_skipped(small_dataset_dir: Path, tmp_path: Path) -> None:
    """With verify_hash=False a changed file is validated on its content instead."""
    target = tmp_path / "ds"
    shutil.copytree(small_dataset_dir, target)
    frames_path = target / FRAMES_FILE
    table = pq.read_table(frames_path)
    pq.write_table(table, frames_path, compression="snappy")  # same rows, other bytes
    assert file_hash(frames_path) != json.loads((target / META_FILE).read_text())["content_hash"]
    with pytest.raises(DatasetError, match="content hash differs"):
        read_dataset(target)
    assert read_dataset(target, verify_hash=False).table.equals(table)


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_writing_onto_a_file_is_refused(small_dataset: Dataset, tmp_path: Path) -> None:
    path = tmp_path / "ds"
    path.write_text("not a dataset")
    with pytest.raises(DatasetError, match=re.escape(f"{path}: exists and is not a folder")):
        write_dataset(small_dataset, path, overwrite=True)
    assert path.read_text() == "not a dataset"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_failed_final_rename_restores_the_old_dataset(
    small_dataset: Dataset, small_dataset_dir: Path, tmp_path: Path, monkeypatch
) -> None:
    target = tmp_path / "ds"
    shutil.copytree(small_dataset_dir, target)
    original = (target / "dataset.json").read_text()
    real_rename = Path.rename

    def failing_rename(self: Path, destination):
        if self.name.startswith(".ds.tmp-"):
            raise OSError("disk full")
        return real_rename(self, destination)

    monkeypatch.setattr(Path, "rename", failing_rename)
    with pytest.raises(OSError, match="disk full"):
        write_dataset(small_dataset, target, overwrite=True)
    assert (target / "dataset.json").read_text() == original
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_leftover_staging_folder_of_a_crashed_writer_is_cleared(small_dataset: Dataset, tmp_path: Path) -> None:
    (tmp_path / ".ds.tmp-99999999").mkdir()  # above any pid_max: no live writer
    write_dataset(small_dataset, tmp_path / "ds")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
