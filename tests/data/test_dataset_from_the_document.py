"""A dataset written from docs/dataset.md alone, by a program that knows nothing of imureach
(pyarrow, json, hashlib, numpy), is read by imureach with every value as written."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from imureach.data.dataset import read_dataset

RATE_HZ, FRAMES = 100.0, 150  # not the defaults, so that a default cannot pass for a value read
CELLS = ["A0", "B3", "E1", "C2"]
SPLITS = ["train", "train", "train", "test"]
SESSIONS = [0, 0, 1, 2]
BOARD = {"columns": 5, "rows": 4, "cell_size_m": 0.12, "centre_height_m": 1.1}
FIELD_UT = [18.0, 20.0, -40.0]
EXTRA = {"writer": "another lab's recorder", "calibration": {"done": True, "temperature_c": 23.5}}


def _target(cell: str) -> np.ndarray:
    """The centre of a cell on the board surface (y = 0), board frame, m, from the document's board frame."""
    column, row = ord(cell[0]) - ord("A"), int(cell[1:])
    size = BOARD["cell_size_m"]
    return np.array([(column + 0.5) * size - BOARD["columns"] * size / 2, 0.0,
                     (row + 0.5) * size - BOARD["rows"] * size / 2])


def _episode(index: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """One reach with both bands held level (sensor axes = board axes): the axis pointing up reads
    +9.81 m/s^2, the magnetometer the Earth's field, the gyroscope a little noise."""
    target = _target(CELLS[index]) + np.array([0.0, -0.04, 0.0])  # the wrist stops in front of the board
    start = np.array([0.1, -0.35, -0.35])
    s = np.linspace(0.0, 1.0, FRAMES)[:, None]
    wrist = start + (target - start) * (10 * s**3 - 15 * s**4 + 6 * s**5)  # minimum jerk
    shoulder = np.tile([0.15, -0.55, 0.25], (FRAMES, 1))
    columns = {"shoulder": shoulder, "elbow": (shoulder + wrist) / 2 + [0.0, 0.0, -0.1], "wrist": wrist}
    values = {f"{m}_{a}": columns[m][:, i] for m in columns for i, a in enumerate("xyz")}
    for band in ("wrist", "upper_arm"):
        for i, axis in enumerate("xyz"):
            values[f"{band}_gyro_{axis}"] = rng.normal(0.0, 0.02, FRAMES)
            values[f"{band}_accel_{axis}"] = rng.normal(9.80665 if axis == "z" else 0.0, 0.05, FRAMES)
            values[f"{band}_mag_{axis}"] = rng.normal(FIELD_UT[i], 0.5, FRAMES)
    values.update({f"target_{a}": np.full(FRAMES, wrist[-1, i]) for i, a in enumerate("xyz")})
    return values


def _write(folder: Path) -> dict:
    """The folder as the document describes it; returns what was written, for comparison."""
    rng = np.random.default_rng(3)
    episodes = [_episode(i, rng) for i in range(len(CELLS))]
    n = len(episodes) * FRAMES
    per_frame = {name: np.concatenate([e[name] for e in episodes]) for name in episodes[0]}
    float32 = {name: pa.array(v, pa.float32()) for name, v in per_frame.items() if "accel" not in name}
    table = pa.table({
        "episode_index": pa.array(np.repeat([10, 11, 12, 20], FRAMES), pa.int64()),
        "frame_index": pa.array(np.tile(np.arange(FRAMES), len(episodes)), pa.int32()),
        "timestamp": pa.array(np.tile(np.arange(FRAMES) / RATE_HZ, len(episodes)), pa.float64()),
        "split": pa.array(np.repeat(SPLITS, FRAMES), pa.string()),
        "participant": pa.array(["s07"] * n, pa.string()),
        "session": pa.array(np.repeat(SESSIONS, FRAMES), pa.int64()),  # int64: the document says it is cast
        "target_cell": pa.array(np.repeat(CELLS, FRAMES), pa.string()),
        **float32,
        **{name: pa.array(v, pa.float64()) for name, v in per_frame.items() if "accel" in name},  # cast too
        "room_temperature_c": pa.array(np.full(n, 22.5), pa.float64()),  # a column of the writer's own
    })
    folder.mkdir()
    pq.write_table(table, folder / "episodes.parquet", compression="snappy")
    digest = hashlib.sha256((folder / "episodes.parquet").read_bytes()).hexdigest()
    meta = {
        "format": "imureach.dataset", "schema_version": 1, "sample_rate_hz": RATE_HZ,
        "episode_length": FRAMES,
        "participants": [{"name": "s07", "upper_arm_m": 0.31, "forearm_m": 0.27, "height_m": 1.82,
                          "arm": "right"}],
        "board": BOARD, "splits": {"train": 3, "test": 1}, "gravity_m_s2": [0, 0, -9.80665],
        "magnetic_field_uT": FIELD_UT, "source": {"kind": "another-recorder"}, "extra": EXTRA,
        "content_hash": "sha256:" + digest,
    }
    (folder / "dataset.json").write_text(json.dumps(meta, indent=1))
    return {"per_frame": per_frame, "digest": digest}


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> tuple[Path, dict]:
    folder = tmp_path_factory.mktemp("foreign") / "dataset"
    return folder, _write(folder)


def test_the_metadata_is_read_as_written(written) -> None:
    folder, what = written
    meta = read_dataset(folder).meta
    assert (meta.sample_rate_hz, meta.episode_length) == (RATE_HZ, FRAMES)
    assert meta.splits == {"train": 3, "test": 1}
    (person,) = meta.participants
    assert (person.name, person.upper_arm_m, person.forearm_m, person.height_m, person.arm) == (
        "s07", 0.31, 0.27, 1.82, "right")
    board = meta.board
    assert (board.columns, board.rows, board.cell_size_m, board.centre_height_m) == (5, 4, 0.12, 1.1)
    assert meta.magnetic_field_uT == tuple(FIELD_UT) and meta.source == {"kind": "another-recorder"}
    assert meta.extra == EXTRA and meta.content_hash == "sha256:" + what["digest"]


def test_the_frames_are_read_as_written(written) -> None:
    folder, what = written
    dataset = read_dataset(folder)
    episodes = dataset.episodes()
    assert episodes.episode_index.tolist() == [10, 11, 12, 20] and episodes.session.tolist() == SESSIONS
    assert episodes.target_cell.tolist() == CELLS and episodes.split.tolist() == SPLITS
    for name in ("wrist_accel_z", "upper_arm_gyro_y", "upper_arm_mag_x", "elbow_z", "target_x"):
        read = dataset.frames((name,))[..., 0]
        np.testing.assert_array_equal(read, what["per_frame"][name].astype(np.float32).reshape(4, FRAMES))
    np.testing.assert_allclose(dataset.frames(("timestamp",))[1, :, 0], np.arange(FRAMES) / RATE_HZ)
    assert dataset.has("room_temperature_c") and dataset.column("room_temperature_c")[0] == 22.5


def test_each_target_lies_in_front_of_its_cell(written) -> None:
    dataset = read_dataset(written[0])
    targets = dataset.frames(("target_x", "target_y", "target_z"))[:, 0]
    for target, cell in zip(targets, dataset.episodes().target_cell):
        centre = dataset.meta.board.cell_centre(cell)  # imureach's board geometry agrees with the document's
        np.testing.assert_allclose(target, centre + [0.0, -0.04, 0.0], atol=1e-6)
