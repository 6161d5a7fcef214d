"""A dataset is a folder: ``episodes.parquet`` (one row per frame) and ``dataset.json``.

Writing is atomic: everything goes to a temporary folder beside the target, which is renamed
into place only when complete, so an interrupted run never leaves half a dataset.
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from imureach.atomic import recover, write_folder
from imureach.config import ConfigError
from imureach.data.errors import DatasetError, NoTorsoBandError
from imureach.data.meta import DatasetMeta
from imureach.data.schema import (
    COLUMNS_BY_NAME,
    FRAMES_FILE,
    IMU_CHANNELS,
    META_FILE,
    TORSO_CHANNELS,
    TORSO_COLUMNS,
    TORSO_QUAT_COLUMNS,
    arrow_schema,
    channels_for,
    schema_version_for,
)
from imureach.data.validate import validate_table
from imureach.errors import InputError
from imureach.outputs import DATASET, check_replace
from imureach.textfile import read_text

__all__ = ["Dataset", "DatasetError", "NoTorsoBandError", "read_dataset", "write_dataset", "file_hash"]

HASH_FORM = re.compile(r"sha256:[0-9a-f]{64}")  # content_hash: the SHA-256 of episodes.parquet's bytes


@dataclass(frozen=True)
class EpisodeIndex:
    """Per-episode labels, each an (E,) array in dataset order."""

    episode_index: np.ndarray
    split: np.ndarray
    participant: np.ndarray
    session: np.ndarray
    target_cell: np.ndarray

    def __len__(self) -> int:
        return len(self.episode_index)

    @property
    def donnings(self) -> np.ndarray:
        """(E,) str: each episode's donning (donning_labels)."""
        return donning_labels(self.participant, self.session)


def donning_labels(participant: np.ndarray, session: np.ndarray) -> np.ndarray:
    """(E,) str: each episode's donning, participant and session ("p1/3"): the bands are put on
    once per donning, so a mount is fitted per donning (imureach.features.mount)."""
    return np.char.add(np.char.add(np.asarray(participant).astype(str), "/"), np.asarray(session).astype(str))


@dataclass(frozen=True)
class Dataset:
    """Episodes in memory: the frame table (validated, contiguous episodes) and its metadata."""

    meta: DatasetMeta
    table: pa.Table

    @classmethod
    def from_arrays(
        cls,
        meta: DatasetMeta,
        per_frame: dict[str, np.ndarray],
        per_episode: dict[str, np.ndarray],
    ) -> "Dataset":
        """Build from (E, T) arrays per frame column and (E,) arrays per episode column."""
        n_episodes, n_frames = next(iter(per_frame.values())).shape
        columns: dict[str, np.ndarray] = {}
        for name, values in per_frame.items():
            columns[name] = np.asarray(values).reshape(n_episodes * n_frames)
        for name, values in per_episode.items():
            columns[name] = np.repeat(np.asarray(values), n_frames)
        schema = arrow_schema(list(columns))
        arrays = [pa.array(columns[f.name], type=f.type) for f in schema]
        return cls(with_band_layout(meta, list(columns)), pa.Table.from_arrays(arrays, schema=schema))

    @property
    def n_episodes(self) -> int:
        return self.table.num_rows // self.meta.episode_length

    def has(self, name: str) -> bool:
        return name in self.table.column_names

    @property
    def has_torso(self) -> bool:
        """Whether the dataset was recorded with the third band, on the sternum."""
        return all(self.has(name) for name in TORSO_CHANNELS)

    def column(self, name: str) -> np.ndarray:
        """(N_rows,) values of one column, dataset order."""
        if name not in self.table.column_names:
            if name in TORSO_COLUMNS:
                raise NoTorsoBandError(
                    f"column {name!r}: this dataset has no torso band (a two-band recording, schema version "
                    f"{self.meta.schema_version}); record it with the torso band (`imureach simulate --torso`), "
                    "or use a model or option that needs only the arm's two bands")
            raise KeyError(f"column {name!r} not in dataset (have {self.table.column_names})")
        return self.table.column(name).to_numpy()

    def frames(self, names: tuple[str, ...] | list[str], split: str | None = None) -> np.ndarray:
        """(E, T, C) values of the named columns, per episode and frame."""
        rows = self._rows(split)
        stacked = np.stack([self.column(name)[rows] for name in names], axis=-1)
        return stacked.reshape(-1, self.meta.episode_length, len(names))

    def imu(self, split: str | None = None) -> np.ndarray:
        """(E, T, 18) float32 the arm's two bands (IMU_CHANNELS), each in its sensor frame, SI units."""
        return self.frames(IMU_CHANNELS, split).astype(np.float32)

    def torso(self, split: str | None = None) -> np.ndarray:
        """(E, T, 9) float32 the torso band (TORSO_CHANNELS: gyro rad/s, accel m/s^2, mag uT, sensor frame);
        NoTorsoBandError, naming the fix, for a dataset without it."""
        return self.frames(TORSO_CHANNELS, split).astype(np.float32)

    def torso_quat(self, split: str | None = None) -> np.ndarray:
        """(E, T, 4) the torso sensor's true rotation to the board frame (w, x, y, z), simulated data."""
        return self.frames(TORSO_QUAT_COLUMNS, split)

    def episodes(self, split: str | None = None) -> EpisodeIndex:
        first = self._rows(split)[:: self.meta.episode_length]
        return EpisodeIndex(
            episode_index=self.column("episode_index")[first],
            split=self.column("split")[first].astype(str),
            participant=self.column("participant")[first].astype(str),
            session=self.column("session")[first],
            target_cell=self.column("target_cell")[first].astype(str),
        )

    def _rows(self, split: str | None) -> np.ndarray:
        if split is None:
            return np.arange(self.table.num_rows)
        if split not in self.meta.splits:
            raise InputError(f"split {split!r} not in dataset (have {sorted(self.meta.splits)})")
        return np.flatnonzero(self.column("split") == split)


def with_band_layout(meta: DatasetMeta, names: list[str]) -> DatasetMeta:
    """``meta`` with the schema version and channels of a table with columns ``names``: version 1 and the
    arm's 18 channels without the torso band (as before it existed), version 2 and 27 channels with it."""
    return meta.replace(schema_version=schema_version_for(names), channels=channels_for(names))


def file_hash(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return "sha256:" + digest.hexdigest()


def write_dataset(dataset: Dataset, path: str | os.PathLike, overwrite: bool = False) -> DatasetMeta:
    """Write atomically to folder ``path``; returns the metadata as written (with its hash)."""
    target = Path(path)
    recover(target)  # first: a previous copy a killed writer left hidden counts as existing
    if target.exists() and not target.is_dir():
        raise DatasetError(f"{target}: exists and is not a folder; choose another path for the dataset")
    if target.exists() and not overwrite:
        raise DatasetError(f"{target}: already exists; choose another folder, or pass --overwrite to replace it")
    check_replace(target, DATASET, overwrite=True)  # --overwrite replaces a dataset, never a checkpoint or a recording
    return write_folder(target, lambda staging: _write_files(dataset, staging))


def _write_files(dataset: Dataset, folder: Path) -> DatasetMeta:
    frames_path = folder / FRAMES_FILE
    # Fixed writer options keep the bytes (and so the content hash) reproducible.
    pq.write_table(dataset.table, frames_path, compression="zstd", row_group_size=64 * 1024)
    meta = with_band_layout(dataset.meta, dataset.table.column_names).replace(content_hash=file_hash(frames_path))
    meta_path = folder / META_FILE
    meta_path.write_text(meta.to_json())
    for file in (frames_path, meta_path):
        with open(file, "rb") as handle:
            os.fsync(handle.fileno())
    return meta


def read_dataset(path: str | os.PathLike, verify_hash: bool = True) -> Dataset:
    """Read and validate a dataset folder; any problem raises DatasetError naming the fix."""
    folder = Path(path)
    recover(folder)  # a writer killed mid-swap left the previous copy hidden beside it
    meta_path, frames_path = folder / META_FILE, folder / FRAMES_FILE
    if not folder.is_dir():
        raise DatasetError(
            f"{folder}: not a dataset folder (expected {META_FILE} and {FRAMES_FILE} inside); "
            "create one with `imureach simulate --out DIR`"
        )
    for file in (meta_path, frames_path):
        if not file.is_file():
            raise DatasetError(f"{file}: missing; a dataset folder holds both {META_FILE} and {FRAMES_FILE}")
    try:
        text = read_text(meta_path, "restore it from a copy or re-create the dataset", DatasetError)
        meta = DatasetMeta.from_json(text, where=str(meta_path))
    except ConfigError as error:
        raise DatasetError(str(error)) from None
    if verify_hash:
        _check_hash(meta, meta_path, frames_path)
    table = _read_table(frames_path)
    table = validate_table(table, meta, where=str(frames_path))
    return Dataset(meta, table)


def _check_hash(meta: DatasetMeta, meta_path: Path, frames_path: Path) -> None:
    # every dataset imureach writes carries its hash; without one a changed file would go unnoticed
    if not meta.content_hash:
        raise DatasetError(
            f"{meta_path}: content_hash missing, so {FRAMES_FILE} cannot be checked; re-create the dataset, or "
            f'set "content_hash" to "sha256:" followed by the output of `sha256sum {frames_path}`'
        )
    _check_hash_form(meta.content_hash, meta_path, frames_path)
    if file_hash(frames_path) != meta.content_hash:
        raise DatasetError(
            f"{frames_path}: content hash differs from {META_FILE} (the file changed after it was "
            "written); restore it, or re-create the dataset so dataset.json describes it"
        )


def _check_hash_form(content_hash: str, meta_path: Path, frames_path: Path) -> None:
    """A hash imureach cannot compare is named as such, not as a changed file."""
    if HASH_FORM.fullmatch(content_hash):
        return
    if re.fullmatch(r"[0-9a-fA-F]{64}", content_hash):
        raise DatasetError(f'{meta_path}: content_hash {content_hash!r} lacks the "sha256:" prefix; '
                           f'set it to "sha256:{content_hash.lower()}"')
    raise DatasetError(f'{meta_path}: content_hash {content_hash!r} is not "sha256:" and 64 lowercase hex '
                       f'digits; set it to "sha256:" followed by the output of `sha256sum {frames_path}`')


def _read_table(path: Path) -> pa.Table:
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as error:
        raise DatasetError(f"{path}: cannot be read as Parquet ({error}); re-create or re-export it") from None
    known = [name for name in table.column_names if name in COLUMNS_BY_NAME]
    return table.select(known + [n for n in table.column_names if n not in COLUMNS_BY_NAME])
