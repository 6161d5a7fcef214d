"""Checks that ``episodes.parquet`` agrees with the schema and with ``dataset.json``.

Each check raises DatasetError whose message names the file, the column or episode, and the fix.
"""

from __future__ import annotations

import difflib
import hashlib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from imureach.data.errors import DatasetError
from imureach.data.meta import DatasetMeta
from imureach.data.schema import (
    BANDS,
    COLUMNS,
    COLUMNS_BY_NAME,
    FULL_RANGE,
    IMU_CHANNELS,
    MARKER_COLUMNS,
    MAX_POSITION_M,
    REQUIRED_COLUMNS,
    SPLITS,
    TARGET_COLUMNS,
    TORSO_BAND,
    TORSO_CHANNELS,
    TORSO_QUAT_COLUMNS,
    TWO_BAND_SCHEMA_VERSION,
    UNITS,
    channels_for,
    has_torso_band,
)

RANGE_MARGIN = 1.1  # over a sensor's full range: what its calibration's scale and offset may add


def validate_table(table: pa.Table, meta: DatasetMeta, where: str) -> pa.Table:
    """Validated table, columns cast to the schema's types (extra columns kept at the end)."""
    _check_columns(table, where)
    _check_torso_columns(table, meta, where)
    _check_meta(meta, table.column_names, where)
    table = _cast(table, where)
    _check_finite(table, where)
    starts = _check_episode_layout(table, meta, where)
    _check_constant_per_episode(table, starts, meta.episode_length, where)
    _check_timestamps(table, meta.episode_length, where)
    _check_duplicate_content(table, starts, meta.episode_length, where)
    _check_labels(table, starts, meta, where)
    _check_unit_plausibility(table, where)
    _check_full_range(table, where)
    return table


def _check_meta(meta: DatasetMeta, names: list[str], where: str) -> None:
    meta_file = Path(where).with_name("dataset.json")
    expected = channels_for(names)
    if tuple(meta.channels) != expected:
        raise DatasetError(f"{meta_file}: channels {list(meta.channels)} differ from the schema's {list(expected)}")
    if meta.episode_length < 2:
        raise DatasetError(f"{meta_file}: episode_length must be at least 2 frames (got {meta.episode_length})")


def _check_columns(table: pa.Table, where: str) -> None:
    present = set(table.column_names)
    for name in REQUIRED_COLUMNS:
        if name in present:
            continue
        unknown = [c for c in table.column_names if c not in COLUMNS_BY_NAME]
        close = difflib.get_close_matches(name, unknown, n=1, cutoff=0.75)
        hint = f"rename column {close[0]!r} to {name!r}" if close else f"add column {name!r}"
        raise DatasetError(f"{where}: column {name!r} missing; {hint}")


def _check_torso_columns(table: pa.Table, meta: DatasetMeta, where: str) -> None:
    """The torso band comes whole (its 9 channels, and its 4 true-rotation columns all or none) and only
    in a dataset of schema version 2."""
    names = table.column_names
    for group, what in ((TORSO_CHANNELS, "channels"), (TORSO_QUAT_COLUMNS, "true-rotation columns")):
        present = [name for name in group if name in names]
        if present and len(present) < len(group):
            missing = [name for name in group if name not in names]
            raise DatasetError(
                f"{where}: the torso band's {len(group)} {what} come all or none, and {missing} are missing; "
                f"add them, or drop every {TORSO_BAND}_* column for a two-band dataset")
    if has_torso_band(names) and not all(name in names for name in TORSO_CHANNELS):
        raise DatasetError(f"{where}: the torso band's true rotation ({list(TORSO_QUAT_COLUMNS)}) without its "
                           f"channels ({TORSO_CHANNELS[0]} .. {TORSO_CHANNELS[-1]}); add them, or drop the rotation")
    if has_torso_band(names) and meta.schema_version == TWO_BAND_SCHEMA_VERSION:
        raise DatasetError(f"{Path(where).with_name('dataset.json')}: schema_version is 1, which has no torso band, "
                           f"but {Path(where).name} holds its columns; set schema_version to 2")


def _bands(table: pa.Table) -> tuple[str, ...]:
    """The bands present: the arm's two, and the torso band where the dataset has it."""
    return BANDS + ((TORSO_BAND,) if has_torso_band(table.column_names) else ())


def _cast(table: pa.Table, where: str) -> pa.Table:
    fields = []
    arrays = []
    for name in table.column_names:
        column = table.column(name)
        spec = COLUMNS_BY_NAME.get(name)
        if spec is not None and column.type != spec.type:
            is_string = pa.types.is_string(column.type) or pa.types.is_large_string(column.type)
            if pa.types.is_string(spec.type) != is_string:
                raise DatasetError(f"{where}: column {name!r} has type {column.type}, expected {spec.type}")
            try:
                column = column.cast(spec.type)
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError) as error:
                raise DatasetError(f"{where}: column {name!r} cannot be read as {spec.type} ({error})") from None
        fields.append(pa.field(name, column.type))
        arrays.append(column)
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def _check_finite(table: pa.Table, where: str) -> None:
    for spec in COLUMNS:
        if spec.name not in table.column_names:
            continue
        column = table.column(spec.name)
        if column.null_count:
            row = int(np.flatnonzero(column.is_null().to_numpy(zero_copy_only=False))[0])
            raise DatasetError(f"{where}: column {spec.name!r} has {column.null_count} missing values "
                               f"(first at {_row_label(table, row)}); fill or drop those episodes")
        if pa.types.is_floating(spec.type):
            values = column.to_numpy()
            bad = ~np.isfinite(values)
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                raise DatasetError(
                    f"{where}: column {spec.name!r} has {int(bad.sum())} NaN or infinite values "
                    f"(first at {_row_label(table, row)}); interpolate them or drop those episodes"
                )


def _row_label(table: pa.Table, row: int) -> str:
    episode = table.column("episode_index")[row].as_py()
    frame = table.column("frame_index")[row].as_py()
    return f"episode {episode}, frame {frame}"


def _check_episode_layout(table: pa.Table, meta: DatasetMeta, where: str) -> np.ndarray:
    """Row index where each episode starts; episodes must be contiguous and complete."""
    episode = table.column("episode_index").to_numpy()
    frame = table.column("frame_index").to_numpy()
    if len(episode) == 0:
        raise DatasetError(f"{where}: holds no frames; a dataset needs at least one episode")
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    lengths = np.diff(np.r_[starts, len(episode)])
    ids = episode[starts]
    unique, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        dup = int(unique[counts > 1][0])
        raise DatasetError(
            f"{where}: episode {dup} appears in {int(counts[counts > 1][0])} separate blocks of rows "
            "(duplicated episode); give each episode its own episode_index and keep its rows together"
        )
    wrong = np.flatnonzero(lengths != meta.episode_length)
    if len(wrong):
        i = wrong[0]
        raise DatasetError(
            f"{where}: episode {int(ids[i])} has {int(lengths[i])} frames, expected {meta.episode_length} "
            "(dataset.json episode_length); drop it or resample it to that length"
        )
    expected = np.tile(np.arange(meta.episode_length), len(starts))
    mismatch = np.flatnonzero(frame != expected)
    if len(mismatch):
        row = int(mismatch[0])
        raise DatasetError(
            f"{where}: episode {int(episode[row])}: frame_index is {int(frame[row])} at position "
            f"{row - int(starts[row // meta.episode_length])}, expected 0..{meta.episode_length - 1} in order "
            "(duplicated or missing frame); sort rows by episode_index and frame_index"
        )
    return starts


def _check_constant_per_episode(table: pa.Table, starts: np.ndarray, length: int, where: str) -> None:
    for spec in COLUMNS:
        if not spec.per_episode or spec.name not in table.column_names or spec.name == "episode_index":
            continue
        values = table.column(spec.name).to_numpy(zero_copy_only=False).reshape(len(starts), length)
        varies = np.flatnonzero((values != values[:, :1]).any(axis=1))
        if len(varies):
            episode = table.column("episode_index")[int(starts[varies[0]])].as_py()
            raise DatasetError(
                f"{where}: column {spec.name!r} changes within episode {episode}; "
                "it must hold one value per episode"
            )


def _check_labels(table: pa.Table, starts: np.ndarray, meta: DatasetMeta, where: str) -> None:
    first = pa.array(starts)
    splits = pc.take(table.column("split"), first).to_numpy(zero_copy_only=False)
    bad = sorted(set(splits) - set(SPLITS))
    if bad:
        raise DatasetError(f"{where}: column 'split' holds {bad}; allowed values are {list(SPLITS)}")
    names = {p.name for p in meta.participants}
    participants = set(pc.take(table.column("participant"), first).to_numpy(zero_copy_only=False))
    if participants - names:
        raise DatasetError(
            f"{where}: participant(s) {sorted(participants - names)} not listed in dataset.json participants "
            f"({sorted(names)}); add them there with their arm lengths"
        )
    for cell in set(pc.take(table.column("target_cell"), first).to_numpy(zero_copy_only=False)):
        try:
            meta.board.cell_index(cell)
        except ValueError as error:
            raise DatasetError(f"{where}: column 'target_cell': {error}") from None
    counts = {split: int((splits == split).sum()) for split in SPLITS if (splits == split).any()}
    if meta.splits and counts != dict(meta.splits):
        raise DatasetError(
            f"{where}: episodes per split are {counts} but dataset.json splits says {dict(meta.splits)}; "
            "re-create dataset.json or the episodes"
        )


def _check_timestamps(table: pa.Table, length: int, where: str) -> None:
    stamps = table.column("timestamp").to_numpy().reshape(-1, length)
    steps = np.diff(stamps, axis=1)
    bad = np.argwhere(steps <= 0)
    if len(bad):
        e, f = bad[0]
        episode = table.column("episode_index")[int(e) * length].as_py()
        raise DatasetError(
            f"{where}: episode {episode}: timestamp does not increase at frame {f + 1} "
            f"({stamps[e, f + 1]:.4f} s after {stamps[e, f]:.4f} s); timestamps must be strictly increasing"
        )


def _check_duplicate_content(table: pa.Table, starts: np.ndarray, length: int, where: str) -> None:
    imu = np.stack([table.column(name).to_numpy() for name in IMU_CHANNELS], axis=-1)
    imu = np.ascontiguousarray(imu.reshape(len(starts), length * len(IMU_CHANNELS)))
    seen: dict[bytes, int] = {}
    episode = table.column("episode_index").to_numpy()
    for i, row in enumerate(imu):
        key = hashlib.blake2b(row.tobytes(), digest_size=16).digest()
        if key in seen:
            first, second = int(episode[starts[seen[key]]]), int(episode[starts[i]])
            raise DatasetError(
                f"{where}: episodes {first} and {second} hold identical IMU data (a copied episode); "
                "remove the copy"
            )
        seen[key] = i


def _check_unit_plausibility(table: pa.Table, where: str) -> None:
    """Catch data in the wrong unit: g instead of m/s^2, deg/s instead of rad/s, mm instead of m."""
    def norms(prefix: str) -> np.ndarray:
        cols = [table.column(f"{prefix}_{a}").to_numpy().astype(np.float64) for a in "xyz"]
        return np.sqrt(sum(c * c for c in cols))

    for band in _bands(table):
        accel = float(np.median(norms(f"{band}_accel")))
        if not 4.0 <= accel <= 20.0:
            hint = " (looks like g: multiply by 9.80665)" if 0.4 <= accel <= 2.0 else ""
            raise DatasetError(
                f"{where}: {band}_accel median magnitude is {accel:.3g}, expected about 9.81 m/s^2{hint}"
            )
        gyro = float(np.percentile(norms(f"{band}_gyro"), 99))  # not the maximum: one spike is not a unit
        if gyro > 60.0:
            raise DatasetError(
                f"{where}: {band}_gyro's 99th percentile magnitude is {gyro:.3g}, above any rad/s a human arm "
                "makes (looks like deg/s: multiply by pi/180)"
            )
        mag = float(np.median(norms(f"{band}_mag")))
        if not 5.0 <= mag <= 500.0:
            hint = " (looks like gauss: multiply by 100)" if 0.05 <= mag <= 5.0 else ""
            raise DatasetError(f"{where}: {band}_mag median magnitude is {mag:.3g}, expected tens of uT{hint}")
    for marker in ("shoulder", "elbow", "wrist"):
        reach = float(np.median(norms(marker)))
        if reach > 10.0:
            raise DatasetError(
                f"{where}: {marker} markers are {reach:.3g} from the board origin; positions must be in "
                "metres relative to the board (looks like mm: divide by 1000)"
            )


def _check_full_range(table: pa.Table, where: str) -> None:
    """Catch single-frame spikes the medians above miss: no reading beyond its sensor's full range,
    no position beyond any room."""
    for name in (*channels_for(table.column_names), *MARKER_COLUMNS, *TARGET_COLUMNS):
        quantity = COLUMNS_BY_NAME[name].unit
        values = np.abs(table.column(name).to_numpy())
        row = int(np.argmax(values))
        if quantity in FULL_RANGE and values[row] > FULL_RANGE[quantity] * RANGE_MARGIN:
            raise DatasetError(
                f"{where}: column {name!r} reaches {values[row]:.4g} {UNITS[quantity]} at {_row_label(table, row)}, "
                f"beyond the sensor's full range of {FULL_RANGE[quantity]:.4g} {UNITS[quantity]} (MPU-9250: 2000 "
                "deg/s, 16 g, 4912 uT); a spike or a wrong unit: fix or drop that episode"
            )
        if quantity == "position" and values[row] > MAX_POSITION_M:
            raise DatasetError(
                f"{where}: column {name!r} is {values[row]:.4g} m from the board origin at {_row_label(table, row)}, "
                f"beyond {MAX_POSITION_M:g} m (a spike or a wrong unit); fix or drop that episode"
            )
