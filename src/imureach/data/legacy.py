"""Import of the original lab's recordings: ``TRAIN/`` and ``TEST/`` folders of one pickle per
reaching episode, read through the data-only unpickler, into the standard dataset.

Each file holds a dict: ``imu_data`` (18 x T, rows wrist gyro, accel, mag, then upper-arm gyro,
accel, mag, which is the dataset's channel order) and ``marker_data`` (per rigid body a list of T
(x, y, z): ``shoulder_position``, ``elbow_position``, ``wrist_position``, ``matrix_position`` (the
board) and their rotations, positions in metres). The target cell is in the file name, e.g.
``('A', 0)``. See docs/dataset.md, "Importing the original recordings".
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import imureach
from imureach.config import to_dict
from imureach.data.board import Board
from imureach.data.check import checked_dataset
from imureach.data.dataset import Dataset
from imureach.data.errors import DatasetError
from imureach.data.legacy_units import LegacyUnits
from imureach.data.meta import DatasetMeta, Participant
from imureach.data.safe_pickle import load_data_pickle
from imureach.data.schema import IMU_CHANNELS
from imureach.errors import InputError

SPLIT_FOLDERS = {"train": "TRAIN", "test": "TEST"}
MARKERS = {"shoulder": "shoulder_position", "elbow": "elbow_position", "wrist": "wrist_position"}
BOARD_MARKER = "matrix_position"
CELL_IN_NAME = re.compile(r"\(\s*'([A-Za-z])'\s*,\s*(\d+)\s*\)")
AXES = "xyz"


@dataclass(frozen=True)
class LegacyImportConfig:
    units: LegacyUnits = field(default_factory=LegacyUnits)  # of imu_data; the original did not record them
    sample_rate_hz: float = 60.0
    participant: Participant = field(default_factory=lambda: Participant("p1", 0.29, 0.285))
    # the files carry no donning sessions: each split's files, in name order, are cut into this many
    # contiguous groups, so training can validate on a held-out group
    train_sessions: int = 2
    # "cells": rotate and shift the motion-capture frame onto the board frame by the least-squares
    # fit of each cell's mean final wrist position to the cell's centre; "none": only subtract the
    # board's position, as the original pipeline did (axes stay the motion-capture system's)
    board_fit: str = "cells"

    def __post_init__(self) -> None:
        if self.board_fit not in ("cells", "none"):
            raise InputError(f"board_fit must be 'cells' or 'none', got {self.board_fit!r}")
        if self.train_sessions < 1:
            raise InputError("train_sessions must be at least 1")


@dataclass
class _Episode:
    path: Path
    split: str
    cell: str
    imu: np.ndarray  # (T, 18) dataset units
    markers: dict[str, np.ndarray]  # name -> (T, 3) m, relative to the board marker


def cell_of_name(path: Path, board: Board) -> str:
    match = CELL_IN_NAME.search(path.name)
    if match is None:
        raise DatasetError(f"{path}: no target cell in the file name; expected e.g. \"('A', 0)\" in it")
    cell = f"{match.group(1).upper()}{match.group(2)}"
    board.cell_index(cell)  # raises for a cell off the board
    return cell


def read_episode(path: Path, split: str, config: LegacyImportConfig, board: Board) -> _Episode:
    record = load_data_pickle(path)
    if not isinstance(record, dict) or "imu_data" not in record or "marker_data" not in record:
        raise DatasetError(f"{path}: expected a dict with 'imu_data' and 'marker_data'")
    imu = _numbers(record["imu_data"], path, "imu_data")
    if imu.ndim != 2 or imu.shape[0] != len(IMU_CHANNELS):
        raise DatasetError(f"{path}: imu_data has shape {imu.shape}, expected (18, T)")
    frames = imu.shape[1]
    markers_in = record["marker_data"]
    if not isinstance(markers_in, dict):
        raise DatasetError(f"{path}: marker_data is a {type(markers_in).__name__}, expected a dict of rigid bodies")
    missing = [k for k in (*MARKERS.values(), BOARD_MARKER) if k not in markers_in]
    if missing:
        raise DatasetError(f"{path}: marker_data lacks {missing}")
    _finite(imu.T, path, "imu_data", lambda frame, column: f"row {column} ({IMU_CHANNELS[column]}), frame {frame}")
    board_position = _positions(markers_in[BOARD_MARKER], frames, path, BOARD_MARKER)
    markers = {name: _positions(markers_in[key], frames, path, key) - board_position for name, key in MARKERS.items()}
    return _Episode(path, split, cell_of_name(path, board), (imu.T * config.units.to_si()).astype(np.float32), markers)


def _finite(values: np.ndarray, path: Path, key: str, where) -> None:
    """A NaN or infinite value (a dropped sample, a lost marker) cannot enter a dataset: name the
    file and the first place, so that episode can be repaired or left out."""
    bad = ~np.isfinite(values)
    if bad.any():
        frame, column = (int(i) for i in np.argwhere(bad)[0])
        raise DatasetError(f"{path}: {key} holds {int(bad.sum())} NaN or infinite values (first at "
                           f"{where(frame, column)}); repair the episode or move its file out of the folder")


def _numbers(values, path: Path, key: str) -> np.ndarray:
    try:
        return np.asarray(values, dtype=np.float64)
    except (ValueError, TypeError) as error:  # text, a ragged list, a dict
        raise DatasetError(f"{path}: {key} is not an array of numbers ({error})") from None


def _positions(values, frames: int, path: Path, key: str) -> np.ndarray:
    array = _numbers(values, path, f"marker_data[{key!r}]")
    if array.shape != (frames, 3):
        raise DatasetError(f"{path}: marker_data[{key!r}] has shape {array.shape}, "
                           f"expected ({frames}, 3) like imu_data")
    _finite(array, path, f"marker_data[{key!r}]", lambda frame, axis: f"frame {frame}, {AXES[axis]}")
    return array


def fit_board_frame(episodes: list[_Episode], board: Board) -> tuple[np.ndarray, np.ndarray, float]:
    """Rotation R and offset t with R p + t ~ cell centre for each cell's mean final wrist
    position (Kabsch); returns R, t and the fit's RMS residual in m."""
    cells = sorted({e.cell for e in episodes})
    if len(cells) < 3:
        raise DatasetError(f"the board frame is fitted from at least 3 cells, the files cover {cells}; "
                           "import with board_fit 'none'")
    source = np.array([np.mean([e.markers["wrist"][-1] for e in episodes if e.cell == c], axis=0) for c in cells])
    target = np.array([board.cell_centre(c) for c in cells])
    source_mean, target_mean = source.mean(axis=0), target.mean(axis=0)
    u, _, vt = np.linalg.svd((source - source_mean).T @ (target - target_mean))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rotation = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    offset = target_mean - rotation @ source_mean
    residual = source @ rotation.T + offset - target
    return rotation, offset, float(np.sqrt((residual ** 2).sum(axis=1).mean()))


def import_legacy(folder: str | Path, config: LegacyImportConfig = LegacyImportConfig(),
                  board: Board = Board()) -> Dataset:
    folder = Path(folder)
    episodes = _read_all(folder, config, board)
    frames = {e.imu.shape[0] for e in episodes}
    if len(frames) != 1:
        raise DatasetError(f"{folder}: episodes have different lengths {sorted(frames)}; the dataset needs one length")
    rotation, offset, residual = np.eye(3), np.zeros(3), None
    if config.board_fit == "cells":
        rotation, offset, residual = fit_board_frame(episodes, board)
    dataset = _to_dataset(episodes, frames.pop(), rotation, offset, residual, config, board, folder)
    units = config.units
    hint = (f" (imu_data was read as gyro {units.gyro}, accel {units.accel}, mag {units.mag}; if it holds other "
            "units, give them with --units GYRO,ACCEL,MAG)")
    return checked_dataset(dataset, str(folder), hint)


def _read_all(folder: Path, config: LegacyImportConfig, board: Board) -> list[_Episode]:
    if not folder.is_dir():
        raise DatasetError(f"{folder}: not a folder; expected the original recordings' folder with TRAIN/ and TEST/")
    episodes = []
    for split, name in SPLIT_FOLDERS.items():
        files = sorted(p for p in (folder / name).glob("*") if p.is_file()) if (folder / name).is_dir() else []
        episodes += [read_episode(path, split, config, board) for path in files]
    if not episodes:
        raise DatasetError(f"{folder}: no episode files in {folder / 'TRAIN'} or {folder / 'TEST'}")
    return episodes


def _sessions(episodes: list[_Episode], config: LegacyImportConfig) -> np.ndarray:
    """Session ids: the train files cut into ``train_sessions`` groups, the test files one more."""
    sessions = np.zeros(len(episodes), dtype=np.int32)
    train = [i for i, e in enumerate(episodes) if e.split == "train"]
    for group, members in enumerate(np.array_split(np.array(train, dtype=int), config.train_sessions)):
        sessions[members] = group
    sessions[[i for i, e in enumerate(episodes) if e.split == "test"]] = config.train_sessions
    return sessions


def _to_dataset(episodes, frames, rotation, offset, residual, config, board, folder) -> Dataset:
    count = len(episodes)
    per_frame: dict[str, np.ndarray] = {
        "frame_index": np.broadcast_to(np.arange(frames), (count, frames)),
        "timestamp": np.broadcast_to(np.arange(frames) / config.sample_rate_hz, (count, frames)),
    }
    imu = np.stack([e.imu for e in episodes])
    per_frame.update({name: imu[..., i] for i, name in enumerate(IMU_CHANNELS)})
    for name in MARKERS:
        positions = np.stack([e.markers[name] for e in episodes]) @ rotation.T + offset
        per_frame.update({f"{name}_{axis}": positions[..., i] for i, axis in enumerate(AXES)})
    final = np.stack([e.markers["wrist"][-1] for e in episodes]) @ rotation.T + offset
    per_episode = {
        "episode_index": np.arange(count),
        "split": np.array([e.split for e in episodes], dtype=object),
        "participant": np.array([config.participant.name] * count, dtype=object),
        "session": _sessions(episodes, config),
        "target_cell": np.array([e.cell for e in episodes], dtype=object),
        **{f"target_{axis}": final[:, i] for i, axis in enumerate(AXES)},
    }
    meta = DatasetMeta(
        sample_rate_hz=config.sample_rate_hz, episode_length=frames, participants=(config.participant,), board=board,
        splits={s: sum(e.split == s for e in episodes) for s in SPLIT_FOLDERS if any(e.split == s for e in episodes)},
        source={"kind": "legacy-import", "imureach_version": imureach.__version__, "folder": folder.name,
                "files": [str(e.path.relative_to(folder)) for e in episodes], "config": to_dict(config),
                "board_fit": {"rotation": rotation.tolist(), "offset_m": offset.tolist(), "rms_m": residual}},
    )
    return Dataset.from_arrays(meta, per_frame, per_episode)
