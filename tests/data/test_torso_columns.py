"""The optional torso band in the dataset format: version 1 without it (as before), version 2 with it,
its columns all or none, and a clear error for a reader that asks a two-band dataset for it."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from imureach.data.dataset import Dataset, DatasetError, NoTorsoBandError, file_hash, read_dataset, write_dataset
from imureach.data.schema import (
    FRAMES_FILE,
    IMU_CHANNELS,
    META_FILE,
    TORSO_CHANNELS,
    TORSO_QUAT_COLUMNS,
)
from imureach.data.summary import summarize
from imureach.errors import InputError

NO_TORSO = ("column 'torso_gyro_x': this dataset has no torso band (a two-band recording, schema version 1); "
            "record it with the torso band (`imureach simulate --torso`), or use a model or option that needs "
            "only the arm's two bands")


def with_torso(table: pa.Table) -> pa.Table:
    """The table plus a torso band (the upper arm's readings and rotation under the torso's names)."""
    sources = [name.replace("torso", "upper_arm", 1) for name in TORSO_CHANNELS + TORSO_QUAT_COLUMNS]
    for name, source in zip(TORSO_CHANNELS + TORSO_QUAT_COLUMNS, sources):
        table = table.append_column(name, table.column(source))
    return table


@pytest.fixture(scope="module")
def torso_dataset(small_dataset: Dataset) -> Dataset:
    return Dataset(small_dataset.meta, with_torso(small_dataset.table))


@pytest.fixture(scope="module")
def torso_dir(torso_dataset: Dataset, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("torso") / "ds"
    write_dataset(torso_dataset, path)
    return path


def rewrite(folder: Path, table: pa.Table, **meta_changes) -> Path:
    """A copy of a dataset folder with ``table`` as its frames and a matching hash."""
    meta = json.loads((folder / META_FILE).read_text())
    out = folder.parent / f"changed-{len(list(folder.parent.iterdir()))}"
    out.mkdir()
    pq.write_table(table, out / FRAMES_FILE)
    meta.update(meta_changes, content_hash=file_hash(out / FRAMES_FILE))
    (out / META_FILE).write_text(json.dumps(meta))
    return out


def assert_error(folder: Path, message: str) -> None:
    with pytest.raises(DatasetError) as info:
        read_dataset(folder)
    assert str(info.value) == message


def test_two_band_dataset_reads_as_version_1_without_the_torso(small_dataset_dir: Path) -> None:
    dataset = read_dataset(small_dataset_dir)
    assert dataset.meta.schema_version == 1 and dataset.meta.channels == IMU_CHANNELS
    assert not dataset.has_torso
    assert dataset.imu().shape == (126, 120, 18) and dataset.imu().dtype == np.float32
    with pytest.raises(NoTorsoBandError) as info:
        dataset.torso()
    assert isinstance(info.value, InputError) and str(info.value) == NO_TORSO
    with pytest.raises(NoTorsoBandError, match=re.escape("torso_quat_w")):
        dataset.torso_quat("test")
    with pytest.raises(NoTorsoBandError, match=re.escape(NO_TORSO)):
        dataset.frames(("wrist_gyro_x", *TORSO_CHANNELS))


def test_torso_dataset_round_trip(torso_dataset: Dataset, torso_dir: Path) -> None:
    written = json.loads((torso_dir / META_FILE).read_text())
    assert written["schema_version"] == 2
    assert written["channels"] == list(IMU_CHANNELS + TORSO_CHANNELS)
    back = read_dataset(torso_dir)
    assert back.has_torso and back.meta.schema_version == 2
    assert back.table.equals(torso_dataset.table)
    np.testing.assert_array_equal(back.torso(), torso_dataset.frames(TORSO_CHANNELS))
    assert back.torso("test").shape == (42, 120, 9) and back.torso().dtype == np.float32
    np.testing.assert_array_equal(back.torso_quat(), back.frames([f"upper_arm_quat_{c}" for c in "wxyz"]))
    np.testing.assert_array_equal(back.imu(), torso_dataset.imu())  # the arm's bands as they were


def test_torso_channels_come_all_or_none(small_dataset_dir: Path, torso_dir: Path) -> None:
    table = pq.read_table(torso_dir / FRAMES_FILE)
    folder = rewrite(torso_dir, table.drop_columns(["torso_mag_z"]))
    assert_error(folder, f"{folder / FRAMES_FILE}: the torso band's 9 channels come all or none, and "
                         "['torso_mag_z'] are missing; add them, or drop every torso_* column for a two-band dataset")
    folder = rewrite(torso_dir, table.drop_columns(["torso_quat_x", "torso_quat_y"]))
    assert_error(folder, f"{folder / FRAMES_FILE}: the torso band's 4 true-rotation columns come all or none, and "
                         "['torso_quat_x', 'torso_quat_y'] are missing; add them, or drop every torso_* column for "
                         "a two-band dataset")
    folder = rewrite(torso_dir, table.drop_columns(list(TORSO_CHANNELS)))
    assert_error(folder, f"{folder / FRAMES_FILE}: the torso band's true rotation ({list(TORSO_QUAT_COLUMNS)}) "
                         "without its channels (torso_gyro_x .. torso_mag_z); add them, or drop the rotation")
    # the whole band dropped: a two-band dataset again, which reads once dataset.json says so
    two_band = rewrite(torso_dir, table.drop_columns(list(TORSO_CHANNELS + TORSO_QUAT_COLUMNS)),
                       channels=list(IMU_CHANNELS))
    assert not read_dataset(two_band).has_torso


def test_version_1_cannot_hold_the_torso_and_version_2_may_lack_it(small_dataset_dir: Path, torso_dir: Path) -> None:
    folder = rewrite(torso_dir, pq.read_table(torso_dir / FRAMES_FILE), schema_version=1)
    assert_error(folder, f"{folder / META_FILE}: schema_version is 1, which has no torso band, but "
                         "episodes.parquet holds its columns; set schema_version to 2")
    # another program may write version 2 for a two-band dataset
    folder = rewrite(small_dataset_dir, pq.read_table(small_dataset_dir / FRAMES_FILE), schema_version=2)
    back = read_dataset(folder)
    assert back.meta.schema_version == 2 and not back.has_torso


def test_torso_values_within_the_sensors_full_range(torso_dir: Path) -> None:
    table = pq.read_table(torso_dir / FRAMES_FILE)
    gyro = table.column("torso_gyro_y").to_numpy().copy()
    gyro[130] = 40.0  # rad/s: beyond the MPU-9250's 2000 deg/s with the 10 % margin
    spiked = table.set_column(table.column_names.index("torso_gyro_y"), "torso_gyro_y",
                              pa.array(gyro, type=pa.float32()))
    folder = rewrite(torso_dir, spiked)
    with pytest.raises(DatasetError, match=re.escape("column 'torso_gyro_y' reaches 40 rad/s at episode 1, frame 10")):
        read_dataset(folder)


def test_torso_in_g_is_caught_like_the_arm_bands(torso_dir: Path) -> None:
    table = pq.read_table(torso_dir / FRAMES_FILE)
    for axis in "xyz":
        name = f"torso_accel_{axis}"
        values = table.column(name).to_numpy() / 9.80665
        table = table.set_column(table.column_names.index(name), name, pa.array(values, type=pa.float32()))
    with pytest.raises(DatasetError, match=re.escape("torso_accel median magnitude is")):
        read_dataset(rewrite(torso_dir, table))


def test_summary_says_whether_the_torso_band_is_there(small_dataset: Dataset, torso_dataset: Dataset) -> None:
    assert "bands: wrist, upper_arm (no torso band)" in summarize(small_dataset)
    lines = summarize(torso_dataset)
    assert "bands: wrist, upper_arm, torso" in lines
    assert any(line.startswith("torso: |gyro| max") for line in lines)
