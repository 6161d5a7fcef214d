"""Bad dataset folders: each problem raises DatasetError with a message that names the fix.

Every bad file is the good small dataset with one thing changed, written with a dataset.json whose
content_hash matches the changed file, so the check under test is the one that fires.
"""

from __future__ import annotations

import copy
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imureach.data.board import Board
from imureach.data.dataset import DatasetError, file_hash, read_dataset
from imureach.data.schema import FRAMES_FILE, META_FILE

LENGTH = 120
N_EPISODES = 126


@pytest.fixture(scope="module")
def good_table(small_dataset_dir: Path) -> pa.Table:
    return pq.read_table(small_dataset_dir / FRAMES_FILE)


@pytest.fixture(scope="module")
def good_meta(small_dataset_dir: Path) -> dict[str, Any]:
    return json.loads((small_dataset_dir / META_FILE).read_text())


@pytest.fixture
def meta(good_meta: dict[str, Any]) -> dict[str, Any]:
    """A fresh copy of the good dataset.json for each test to change."""
    return copy.deepcopy(good_meta)


def write_folder(folder: Path, table: pa.Table, meta: dict[str, Any], content_hash: str = "recompute") -> Path:
    """Write ``table`` and ``meta`` as a dataset folder; the hash is recomputed, cleared or kept."""
    folder.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, folder / FRAMES_FILE)
    meta = dict(meta)
    if content_hash == "recompute":
        meta["content_hash"] = file_hash(folder / FRAMES_FILE)
    elif content_hash == "clear":
        meta["content_hash"] = ""
    (folder / META_FILE).write_text(json.dumps(meta, indent=2))
    return folder


def assert_error(folder: Path, message: str) -> None:
    with pytest.raises(DatasetError, match=re.escape(message)) as info:
        read_dataset(folder)
    assert str(info.value) == message


def with_column(table: pa.Table, name: str, values: Any) -> pa.Table:
    index = table.column_names.index(name)
    return table.set_column(index, name, pa.array(values, type=table.schema.field(name).type))


def column(table: pa.Table, name: str) -> np.ndarray:
    return table.column(name).to_numpy(zero_copy_only=False).copy()


def rows_of(episode: int) -> slice:
    return slice(episode * LENGTH, (episode + 1) * LENGTH)


def median_norm(table: pa.Table, prefix: str) -> float:
    cols = [table.column(f"{prefix}_{a}").to_numpy().astype(np.float64) for a in "xyz"]
    return float(np.median(np.sqrt(sum(c * c for c in cols))))


def scaled(table: pa.Table, names: list[str], factor: float) -> pa.Table:
    for name in names:
        table = with_column(table, name, column(table, name) * np.float32(factor))
    return table


# --- the helper itself ------------------------------------------------------------------------


def test_good_table_through_helper_reads(good_table, meta, tmp_path) -> None:
    folder = write_folder(tmp_path / "ds", good_table, meta)
    assert read_dataset(folder).table.equals(good_table)


@pytest.mark.hostile("damaged dataset")
@pytest.mark.parametrize("change", ["clear", "delete"])
def test_a_missing_content_hash_is_refused(good_table, meta, tmp_path, change) -> None:
    folder = write_folder(tmp_path / "ds", good_table, meta, "clear")
    if change == "delete":
        meta.pop("content_hash")
        (folder / META_FILE).write_text(json.dumps(meta))
    assert_error(folder, f"{folder / META_FILE}: content_hash missing, so {FRAMES_FILE} cannot be checked; re-create "
                         f'the dataset, or set "content_hash" to "sha256:" followed by the output of '
                         f"`sha256sum {folder / FRAMES_FILE}`")
    assert read_dataset(folder, verify_hash=False).table.equals(good_table)


# --- the folder and dataset.json --------------------------------------------------------------


@pytest.mark.hostile("damaged dataset")
def test_missing_folder(tmp_path: Path) -> None:
    folder = tmp_path / "nowhere"
    assert_error(
        folder,
        f"{folder}: not a dataset folder (expected dataset.json and episodes.parquet inside); "
        "create one with `imureach simulate --out DIR`",
    )


@pytest.mark.hostile("damaged dataset")
def test_path_is_a_file(tmp_path: Path) -> None:
    path = tmp_path / "episodes.parquet"
    path.write_bytes(b"")
    with pytest.raises(DatasetError, match=re.escape(f"{path}: not a dataset folder")):
        read_dataset(path)


@pytest.mark.hostile("damaged dataset")
def test_missing_dataset_json(good_table, meta, tmp_path) -> None:
    folder = write_folder(tmp_path / "ds", good_table, meta)
    (folder / META_FILE).unlink()
    assert_error(folder,
                 f"{folder / META_FILE}: missing; a dataset folder holds both dataset.json and episodes.parquet")


@pytest.mark.hostile("damaged dataset")
def test_missing_episodes_parquet(good_table, meta, tmp_path) -> None:
    folder = write_folder(tmp_path / "ds", good_table, meta)
    (folder / FRAMES_FILE).unlink()
    assert_error(
        folder, f"{folder / FRAMES_FILE}: missing; a dataset folder holds both dataset.json and episodes.parquet"
    )


@pytest.mark.hostile("damaged dataset")
def test_invalid_json(good_table, meta, tmp_path) -> None:
    folder = write_folder(tmp_path / "ds", good_table, meta)
    text = '{"sample_rate_hz": 60,'
    (folder / META_FILE).write_text(text)
    with pytest.raises(json.JSONDecodeError) as decode:
        json.loads(text)
    assert_error(
        folder,
        f"{folder / META_FILE}: not valid JSON ({decode.value}); rewrite it or re-create the dataset",
    )


@pytest.mark.hostile("damaged dataset")
def test_json_that_is_not_utf8(good_table, meta, tmp_path) -> None:
    folder = write_folder(tmp_path / "ds", good_table, meta)
    (folder / META_FILE).write_bytes(b'{"format": "imureach.dataset\xff"}')
    assert_error(folder, f"{folder / META_FILE}: not UTF-8 text (byte 28 cannot be read); restore it from a copy or "
                         "re-create the dataset")


@pytest.mark.hostile("damaged dataset")
def test_json_nested_too_deeply(good_table, meta, tmp_path) -> None:
    folder = write_folder(tmp_path / "ds", good_table, meta)
    (folder / META_FILE).write_text("[" * 100_000 + "]" * 100_000)
    assert_error(folder, f"{folder / META_FILE}: JSON nested too deeply to be a dataset's; re-create the dataset")


@pytest.mark.hostile("damaged dataset")
def test_json_not_an_object(good_table, meta, tmp_path) -> None:
    folder = write_folder(tmp_path / "ds", good_table, meta)
    (folder / META_FILE).write_text("[1, 2]")
    assert_error(folder, f"{folder / META_FILE}: expected a JSON object at the top level")


@pytest.mark.hostile("damaged dataset")
def test_wrong_schema_version(good_table, meta, tmp_path) -> None:
    meta["schema_version"] = 3
    folder = write_folder(tmp_path / "ds", good_table, meta)
    assert_error(
        folder,
        f"{folder / META_FILE}: schema_version is 3, this imureach reads versions 1 and 2; "
        "re-create the dataset with this version or upgrade imureach",
    )


@pytest.mark.hostile("damaged dataset")
def test_missing_schema_version(good_table, meta, tmp_path) -> None:
    del meta["schema_version"]
    folder = write_folder(tmp_path / "ds", good_table, meta)
    assert_error(
        folder,
        f"{folder / META_FILE}: schema_version is None, this imureach reads versions 1 and 2; "
        "re-create the dataset with this version or upgrade imureach",
    )


@pytest.mark.hostile("damaged dataset")
def test_wrong_format(good_table, meta, tmp_path) -> None:
    meta["format"] = "lerobot"
    folder = write_folder(tmp_path / "ds", good_table, meta)
    assert_error(folder, f"{folder / META_FILE}: format is 'lerobot', expected 'imureach.dataset'")


@pytest.mark.hostile("damaged dataset")
def test_wrong_units_in_json(good_table, meta, tmp_path) -> None:
    meta["units"]["gyro"] = "deg/s"
    folder = write_folder(tmp_path / "ds", good_table, meta)
    assert_error(
        folder,
        f"{folder / META_FILE}: units.gyro is 'deg/s', expected 'rad/s'; "
        "convert the gyro columns to rad/s and set units.gyro",
    )


@pytest.mark.hostile("damaged dataset")
def test_missing_sample_rate(good_table, meta, tmp_path) -> None:
    del meta["sample_rate_hz"]
    folder = write_folder(tmp_path / "ds", good_table, meta)
    assert_error(folder, f"{folder / META_FILE}: sample_rate_hz missing (expected a number, e.g. 60)")


@pytest.mark.hostile("damaged dataset")
def test_sample_rate_not_a_number(good_table, meta, tmp_path) -> None:
    meta["sample_rate_hz"] = "60 Hz"
    folder = write_folder(tmp_path / "ds", good_table, meta)
    assert_error(folder, f"{folder / META_FILE}.sample_rate_hz: expected a number, got '60 Hz'")


@pytest.mark.parametrize("rate, shown", [(0, "0.0"), (-60, "-60.0"), (math.inf, "inf"), (1e9, "1000000000.0"),
                                         (0.5, "0.5"), (math.nan, "nan")])
@pytest.mark.hostile("damaged dataset")
def test_implausible_sample_rate(good_table, meta, tmp_path, rate, shown) -> None:
    meta["sample_rate_hz"] = rate  # json writes Infinity and NaN, which json reads back
    folder = write_folder(tmp_path / "ds", good_table, meta)
    assert_error(folder, f"{folder / META_FILE}: sample_rate_hz is {shown} (expected a finite rate in Hz from 1 to "
                         "10000, e.g. 60)")


@pytest.mark.hostile("damaged dataset")
def test_unknown_key_in_json(good_table, meta, tmp_path) -> None:
    meta["sample_rate"] = 60
    folder = write_folder(tmp_path / "ds", good_table, meta)
    expected = f"{folder / META_FILE}: unknown key(s) ['sample_rate']; known keys are ["
    with pytest.raises(DatasetError, match=re.escape(expected)):
        read_dataset(folder)


@pytest.mark.hostile("damaged dataset")
def test_participant_arm_length_in_mm(good_table, meta, tmp_path) -> None:
    meta["participants"][0]["upper_arm_m"] = 290
    folder = write_folder(tmp_path / "ds", good_table, meta)
    assert_error(
        folder,
        f"{folder / META_FILE}.participants[0]: participant 'p1': upper_arm_m = 290.0 is not a human segment length "
        "in metres (expected 0.1 to 0.6, e.g. 0.29)",
    )


# --- columns ----------------------------------------------------------------------------------


@pytest.mark.hostile("damaged dataset")
def test_missing_column(good_table, meta, tmp_path) -> None:
    folder = write_folder(tmp_path / "ds", good_table.drop_columns(["wrist_mag_y"]), meta)
    assert_error(folder, f"{folder / FRAMES_FILE}: column 'wrist_mag_y' missing; add column 'wrist_mag_y'")


@pytest.mark.hostile("damaged dataset")
def test_misnamed_column_suggests_rename(good_table, meta, tmp_path) -> None:
    names = ["wrist_gyr_x" if n == "wrist_gyro_x" else n for n in good_table.column_names]
    folder = write_folder(tmp_path / "ds", good_table.rename_columns(names), meta)
    assert_error(
        folder, f"{folder / FRAMES_FILE}: column 'wrist_gyro_x' missing; rename column 'wrist_gyr_x' to 'wrist_gyro_x'"
    )


def test_optional_columns_may_be_missing(good_table, meta, tmp_path) -> None:
    optional = [n for n in good_table.column_names if "_quat_" in n] + ["onset_s", "motion_end_s"]
    folder = write_folder(tmp_path / "ds", good_table.drop_columns(optional), meta)
    assert not set(optional) & set(read_dataset(folder).table.column_names)


@pytest.mark.hostile("damaged dataset")
def test_string_column_where_number_expected(good_table, meta, tmp_path) -> None:
    table = good_table.set_column(
        good_table.column_names.index("session"), "session", pa.array(column(good_table, "session").astype(str))
    )
    folder = write_folder(tmp_path / "ds", table, meta)
    assert_error(folder, f"{folder / FRAMES_FILE}: column 'session' has type string, expected int32")


# --- values -----------------------------------------------------------------------------------


@pytest.mark.hostile("damaged dataset")
def test_nan_in_signal_column(good_table, meta, tmp_path) -> None:
    values = column(good_table, "wrist_accel_y")
    values[5 * LENGTH + 17] = np.nan
    values[9 * LENGTH + 3] = np.inf
    folder = write_folder(tmp_path / "ds", with_column(good_table, "wrist_accel_y", values), meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: column 'wrist_accel_y' has 2 NaN or infinite values "
        "(first at episode 5, frame 17); interpolate them or drop those episodes",
    )


@pytest.mark.hostile("damaged dataset")
def test_missing_values_in_signal_column(good_table, meta, tmp_path) -> None:
    values = column(good_table, "upper_arm_gyro_z").tolist()
    values[7 * LENGTH + 44] = None
    folder = write_folder(tmp_path / "ds", with_column(good_table, "upper_arm_gyro_z", values), meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: column 'upper_arm_gyro_z' has 1 missing values "
        "(first at episode 7, frame 44); fill or drop those episodes",
    )


@pytest.mark.hostile("damaged dataset")
def test_episode_of_wrong_length(good_table, meta, tmp_path) -> None:
    keep = np.ones(good_table.num_rows, dtype=bool)
    keep[4 * LENGTH + 110 : 5 * LENGTH] = False  # the last 10 frames of episode 4
    folder = write_folder(tmp_path / "ds", good_table.filter(pa.array(keep)), meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: episode 4 has 110 frames, expected 120 (dataset.json episode_length); "
        "drop it or resample it to that length",
    )


@pytest.mark.hostile("damaged dataset")
def test_frames_out_of_order(good_table, meta, tmp_path) -> None:
    order = np.arange(good_table.num_rows)
    order[[6 * LENGTH + 20, 6 * LENGTH + 21]] = order[[6 * LENGTH + 21, 6 * LENGTH + 20]]
    folder = write_folder(tmp_path / "ds", good_table.take(pa.array(order)), meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: episode 6: frame_index is 21 at position 20, expected 0..119 in order "
        "(duplicated or missing frame); sort rows by episode_index and frame_index",
    )


@pytest.mark.hostile("damaged dataset")
def test_non_monotonic_timestamps(good_table, meta, tmp_path) -> None:
    stamps = column(good_table, "timestamp")
    a, b = 9 * LENGTH + 30, 9 * LENGTH + 31
    stamps[[a, b]] = stamps[[b, a]]
    folder = write_folder(tmp_path / "ds", with_column(good_table, "timestamp", stamps), meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: episode 9: timestamp does not increase at frame 31 "
        f"({stamps[b]:.4f} s after {stamps[a]:.4f} s); timestamps must be strictly increasing",
    )


@pytest.mark.hostile("damaged dataset")
def test_repeated_timestamp(good_table, meta, tmp_path) -> None:
    stamps = column(good_table, "timestamp")
    stamps[100 * LENGTH + 1] = stamps[100 * LENGTH]
    folder = write_folder(tmp_path / "ds", with_column(good_table, "timestamp", stamps), meta)
    with pytest.raises(DatasetError, match=re.escape("episode 100: timestamp does not increase at frame 1 (")):
        read_dataset(folder)


@pytest.mark.hostile("damaged dataset")
def test_duplicated_episode_in_two_blocks(good_table, meta, tmp_path) -> None:
    episode = column(good_table, "episode_index")
    episode[rows_of(12)] = 3  # episodes 3 and 12 are not adjacent
    folder = write_folder(tmp_path / "ds", with_column(good_table, "episode_index", episode), meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: episode 3 appears in 2 separate blocks of rows (duplicated episode); "
        "give each episode its own episode_index and keep its rows together",
    )


@pytest.mark.hostile("damaged dataset")
def test_episode_rows_appended_twice(good_table, meta, tmp_path) -> None:
    table = pa.concat_tables([good_table, good_table.slice(3 * LENGTH, LENGTH)])
    folder = write_folder(tmp_path / "ds", table, meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: episode 3 appears in 2 separate blocks of rows (duplicated episode); "
        "give each episode its own episode_index and keep its rows together",
    )


@pytest.mark.hostile("damaged dataset")
def test_episode_copied_under_new_index(good_table, meta, tmp_path) -> None:
    copy_rows = good_table.slice(3 * LENGTH, LENGTH)
    copy_rows = with_column(copy_rows, "episode_index", np.full(LENGTH, N_EPISODES))
    table = pa.concat_tables([good_table, copy_rows])
    split = column(copy_rows, "split")[0]
    meta["splits"][split] += 1  # so the split counts agree and only the copy is wrong
    folder = write_folder(tmp_path / "ds", table, meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: episodes 3 and {N_EPISODES} hold identical IMU data (a copied episode); "
        "remove the copy",
    )


@pytest.mark.hostile("damaged dataset")
def test_per_episode_column_changes_within_episode(good_table, meta, tmp_path) -> None:
    session = column(good_table, "session")
    session[7 * LENGTH + 60 : 8 * LENGTH] += 1
    folder = write_folder(tmp_path / "ds", with_column(good_table, "session", session), meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: column 'session' changes within episode 7; it must hold one value per episode",
    )


@pytest.mark.hostile("damaged dataset")
def test_target_changes_within_episode(good_table, meta, tmp_path) -> None:
    target = column(good_table, "target_x")
    target[20 * LENGTH + 119] += np.float32(0.01)
    folder = write_folder(tmp_path / "ds", with_column(good_table, "target_x", target), meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: column 'target_x' changes within episode 20; it must hold one value per episode",
    )


@pytest.mark.hostile("damaged dataset")
def test_unknown_split(good_table, meta, tmp_path) -> None:
    split = column(good_table, "split")
    split[rows_of(2)] = "val"
    folder = write_folder(tmp_path / "ds", with_column(good_table, "split", split), meta)
    assert_error(folder, f"{folder / FRAMES_FILE}: column 'split' holds ['val']; allowed values are ['train', 'test']")


@pytest.mark.hostile("damaged dataset")
def test_split_counts_disagree_with_json(good_table, meta, tmp_path) -> None:
    split = column(good_table, "split")
    assert split[0] == "train"
    split[rows_of(0)] = "test"
    folder = write_folder(tmp_path / "ds", with_column(good_table, "split", split), meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: episodes per split are {{'train': 83, 'test': 43}} but dataset.json splits "
        "says {'train': 84, 'test': 42}; re-create dataset.json or the episodes",
    )


@pytest.mark.hostile("damaged dataset")
def test_participant_not_in_json(good_table, meta, tmp_path) -> None:
    participant = column(good_table, "participant")
    participant[rows_of(11)] = "p9"
    folder = write_folder(tmp_path / "ds", with_column(good_table, "participant", participant), meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: participant(s) ['p9'] not listed in dataset.json participants (['p1']); "
        "add them there with their arm lengths",
    )


@pytest.mark.parametrize(
    "cell, problem",
    [
        ("H2", "cell 'H2' is outside the 7x6 board (columns A-G, rows 0-5)"),
        ("A6", "cell 'A6' is outside the 7x6 board (columns A-G, rows 0-5)"),
        ("c3", "cell name 'c3' is not a column letter and a row number, e.g. 'C3'"),
    ],
)
@pytest.mark.hostile("damaged dataset")
def test_invalid_target_cell(good_table, meta, tmp_path, cell, problem) -> None:
    cells = column(good_table, "target_cell")
    cells[rows_of(8)] = cell
    folder = write_folder(tmp_path / "ds", with_column(good_table, "target_cell", cells), meta)
    assert_error(folder, f"{folder / FRAMES_FILE}: column 'target_cell': {problem}")


@pytest.mark.hostile("damaged dataset")
def test_accel_in_g(good_table, meta, tmp_path) -> None:
    accel = [f"{band}_accel_{a}" for band in ("wrist", "upper_arm") for a in "xyz"]
    table = scaled(good_table, accel, 1 / 9.80665)
    magnitude = median_norm(table, "wrist_accel")
    assert 0.95 < magnitude < 1.05
    folder = write_folder(tmp_path / "ds", table, meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: wrist_accel median magnitude is {magnitude:.3g}, expected about 9.81 m/s^2 "
        "(looks like g: multiply by 9.80665)",
    )


@pytest.mark.hostile("damaged dataset")
def test_gyro_in_deg_per_s(good_table, meta, tmp_path) -> None:
    gyro = [f"{band}_gyro_{a}" for band in ("wrist", "upper_arm") for a in "xyz"]
    table = scaled(good_table, gyro, 180 / math.pi)
    cols = [table.column(f"wrist_gyro_{a}").to_numpy().astype(np.float64) for a in "xyz"]
    peak = float(np.percentile(np.sqrt(sum(c * c for c in cols)), 99))
    assert peak > 60.0
    folder = write_folder(tmp_path / "ds", table, meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: wrist_gyro's 99th percentile magnitude is {peak:.3g}, above any rad/s a human "
        "arm makes (looks like deg/s: multiply by pi/180)",
    )


@pytest.mark.parametrize("name, value, unit, limit", [
    ("wrist_accel_y", 1e5, "m/s^2", "156.9"), ("upper_arm_accel_z", -180.0, "m/s^2", "156.9"),
    ("wrist_mag_x", 1e6, "uT", "4912"), ("upper_arm_gyro_x", 40.0, "rad/s", "34.91"),
])
@pytest.mark.hostile("damaged dataset")
def test_a_single_frame_beyond_the_sensor_range_is_refused(good_table, meta, tmp_path, name, value, unit,
                                                          limit) -> None:
    values = column(good_table, name)
    values[rows_of(5)][17] = value  # one frame: every median stays as it was
    folder = write_folder(tmp_path / "ds", with_column(good_table, name, values), meta)
    assert_error(folder, f"{folder / FRAMES_FILE}: column {name!r} reaches {abs(value):.4g} {unit} at episode 5, "
                         f"frame 17, beyond the sensor's full range of {limit} {unit} (MPU-9250: 2000 deg/s, 16 g, "
                         "4912 uT); a spike or a wrong unit: fix or drop that episode")


def test_a_sensor_near_its_full_range_is_accepted(good_table, meta, tmp_path) -> None:
    values = column(good_table, "wrist_gyro_z")
    values[rows_of(5)][17] = -36.0  # 2000 deg/s is 34.9 rad/s; a calibration may add a few percent
    folder = write_folder(tmp_path / "ds", with_column(good_table, "wrist_gyro_z", values), meta)
    assert read_dataset(folder).n_episodes == N_EPISODES


@pytest.mark.hostile("damaged dataset")
def test_a_single_marker_frame_far_away_is_refused(good_table, meta, tmp_path) -> None:
    values = column(good_table, "elbow_x")
    values[rows_of(3)][40] = 250.0
    folder = write_folder(tmp_path / "ds", with_column(good_table, "elbow_x", values), meta)
    assert_error(folder, f"{folder / FRAMES_FILE}: column 'elbow_x' is 250 m from the board origin at episode 3, "
                         "frame 40, beyond 10 m (a spike or a wrong unit); fix or drop that episode")


@pytest.mark.hostile("damaged dataset")
def test_markers_in_mm(good_table, meta, tmp_path) -> None:
    markers = [f"{m}_{a}" for m in ("shoulder", "elbow", "wrist") for a in "xyz"]
    table = scaled(good_table, markers, 1000.0)
    reach = median_norm(table, "shoulder")
    folder = write_folder(tmp_path / "ds", table, meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: shoulder markers are {reach:.3g} from the board origin; positions must be in "
        "metres relative to the board (looks like mm: divide by 1000)",
    )


@pytest.mark.hostile("damaged dataset")
def test_mag_in_gauss(good_table, meta, tmp_path) -> None:
    mag = [f"{band}_mag_{a}" for band in ("wrist", "upper_arm") for a in "xyz"]
    table = scaled(good_table, mag, 0.01)
    magnitude = median_norm(table, "wrist_mag")
    folder = write_folder(tmp_path / "ds", table, meta)
    assert_error(
        folder,
        f"{folder / FRAMES_FILE}: wrist_mag median magnitude is {magnitude:.3g}, expected tens of uT "
        "(looks like gauss: multiply by 100)",
    )


# --- Board ------------------------------------------------------------------------------------


def test_board_cell_names_order() -> None:
    names = Board().cell_names()
    assert len(names) == 42 == Board().n_cells
    assert names[:7] == ["A0", "A1", "A2", "A3", "A4", "A5", "B0"]
    assert names[-1] == "G5"
    assert len(set(names)) == 42
    assert [Board().cell_index(n) for n in names] == [(c, r) for c in range(7) for r in range(6)]
    assert Board(columns=2, rows=3).cell_names() == ["A0", "A1", "A2", "B0", "B1", "B2"]


@pytest.mark.parametrize(
    "name, message",
    [
        ("c3", "cell name 'c3' is not a column letter and a row number, e.g. 'C3'"),
        ("C", "cell name 'C' is not a column letter and a row number, e.g. 'C3'"),
        ("3C", "cell name '3C' is not a column letter and a row number, e.g. 'C3'"),
        ("", "cell name '' is not a column letter and a row number, e.g. 'C3'"),
        ("H0", "cell 'H0' is outside the 7x6 board (columns A-G, rows 0-5)"),
        ("A6", "cell 'A6' is outside the 7x6 board (columns A-G, rows 0-5)"),
        ("G10", "cell 'G10' is outside the 7x6 board (columns A-G, rows 0-5)"),
    ],
)
def test_board_cell_index_errors(name: str, message: str) -> None:
    with pytest.raises(ValueError, match=re.escape(message)) as info:
        Board().cell_index(name)
    assert str(info.value) == message


def test_board_cell_centres() -> None:
    board = Board()
    np.testing.assert_allclose(board.cell_centre("A0"), [-0.30, 0.0, -0.25], atol=1e-12)
    np.testing.assert_allclose(board.cell_centre("G5"), [0.30, 0.0, 0.25], atol=1e-12)
    np.testing.assert_allclose(board.cell_centre("D3"), [0.0, 0.0, 0.05], atol=1e-12)
    np.testing.assert_allclose(Board(cell_size_m=0.2).cell_centre("A0"), [-0.6, 0.0, -0.5], atol=1e-12)


def test_board_cell_of_centres_and_outside() -> None:
    board = Board()
    centres = np.array([board.cell_centre(n) for n in board.cell_names()])
    assert list(board.cell_of(centres[:, 0], centres[:, 2])) == board.cell_names()
    outside = board.cell_of(np.array([-0.36, 0.36, 0.0, 0.0]), np.array([0.0, 0.0, -0.31, 0.31]))
    assert list(outside) == ["", "", "", ""]
    assert board.cell_of(np.zeros((2, 3)), np.zeros((2, 3))).shape == (2, 3)


@settings(max_examples=300, deadline=None)
@given(
    x=st.floats(min_value=-0.35 + 1e-9, max_value=0.35 - 1e-9),
    z=st.floats(min_value=-0.30 + 1e-9, max_value=0.30 - 1e-9),
)
def test_board_cell_of_round_trip(x: float, z: float) -> None:
    board = Board()
    (name,) = board.cell_of(np.array([x]), np.array([z]))
    assert name in board.cell_names()
    centre = board.cell_centre(name)
    half = board.cell_size_m / 2 + 1e-9
    assert abs(x - centre[0]) <= half and abs(z - centre[2]) <= half
    assert board.cell_of(np.array([centre[0]]), np.array([centre[2]]))[0] == name
