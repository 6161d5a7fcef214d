"""Column layout of ``episodes.parquet``: one row per frame, rows ordered by episode then frame.

The 18 IMU channels follow the original device's block order (wrist gyroscope, accelerometer,
magnetometer, then the same for the upper arm), so a legacy stream or file maps onto them
without reordering. A third band, on the sternum, adds 9 optional channels (all or none) and
schema version 2; a dataset without it is written as version 1, byte for byte as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pyarrow as pa

SCHEMA_VERSION = 2  # the newest version this imureach reads and writes: version 1 plus the optional torso band
TWO_BAND_SCHEMA_VERSION = 1  # what a dataset without the torso band is written as, so its bytes stay as they were
SCHEMA_VERSIONS = (1, 2)  # every version this imureach reads
FORMAT_NAME = "imureach.dataset"
FRAMES_FILE = "episodes.parquet"
META_FILE = "dataset.json"

BANDS = ("wrist", "upper_arm")
SENSORS = ("gyro", "accel", "mag")
AXES = ("x", "y", "z")
MARKERS = ("shoulder", "elbow", "wrist")

IMU_CHANNELS: tuple[str, ...] = tuple(
    f"{band}_{sensor}_{axis}" for band in BANDS for sensor in SENSORS for axis in AXES
)
MARKER_COLUMNS: tuple[str, ...] = tuple(f"{m}_{a}" for m in MARKERS for a in AXES)
TARGET_COLUMNS: tuple[str, ...] = tuple(f"target_{a}" for a in AXES)
QUAT_COLUMNS: tuple[str, ...] = tuple(f"{band}_quat_{c}" for band in BANDS for c in "wxyz")
# An optional third band on the sternum: the same sensor and units as the arm's two; absent from a
# two-band dataset, stream or model, which then reads exactly as before.
TORSO_BAND = "torso"
TORSO_CHANNELS: tuple[str, ...] = tuple(f"{TORSO_BAND}_{sensor}_{axis}" for sensor in SENSORS for axis in AXES)
TORSO_QUAT_COLUMNS: tuple[str, ...] = tuple(f"{TORSO_BAND}_quat_{c}" for c in "wxyz")
TORSO_COLUMNS: frozenset[str] = frozenset(TORSO_CHANNELS + TORSO_QUAT_COLUMNS)

# Physical unit of each sensor and of positions and time, as written in dataset.json "units".
UNITS: dict[str, str] = {
    "gyro": "rad/s",
    "accel": "m/s^2",
    "mag": "uT",
    "position": "m",
    "time": "s",
    "quaternion": "1",
}

# Full-scale range of each sensor (the MPU-9250 at its widest settings: 2000 deg/s, 16 g, 4912 uT) in
# dataset units: no reading can exceed it, so a larger value is a spike or a wrong unit.
FULL_RANGE: dict[str, float] = {"gyro": math.radians(2000.0), "accel": 16 * 9.80665, "mag": 4912.0}
MAX_POSITION_M = 10.0  # from the board's origin: beyond any room a reach happens in


@dataclass(frozen=True)
class ColumnSpec:
    name: str
    type: pa.DataType
    unit: str  # key into UNITS, or "" for labels and indices
    required: bool
    per_episode: bool  # constant within an episode
    description: str


def _imu(name: str, required: bool = True) -> ColumnSpec:
    band, sensor, axis = name.rsplit("_", 2)
    return ColumnSpec(name, pa.float32(), sensor, required, False, f"{band} {sensor} {axis}, sensor frame")


COLUMNS: tuple[ColumnSpec, ...] = (
    ColumnSpec("episode_index", pa.int64(), "", True, True, "episode id, unique in the dataset"),
    ColumnSpec("frame_index", pa.int32(), "", True, False, "0 .. episode_length-1"),
    ColumnSpec("timestamp", pa.float64(), "time", True, False, "sampling time since episode start"),
    ColumnSpec("split", pa.string(), "", True, True, "'train' or 'test'"),
    ColumnSpec("participant", pa.string(), "", True, True, "participant name"),
    ColumnSpec("session", pa.int32(), "", True, True, "donning session id, unique in the dataset"),
    ColumnSpec("target_cell", pa.string(), "", True, True, "board cell of the target, e.g. 'C3'"),
    *(_imu(name) for name in IMU_CHANNELS),
    *(_imu(name, required=False) for name in TORSO_CHANNELS),  # all 9 or none
    *(
        ColumnSpec(name, pa.float32(), "position", True, False, "motion-capture marker, board frame")
        for name in MARKER_COLUMNS
    ),
    *(
        ColumnSpec(name, pa.float32(), "position", True, True, "intended final wrist position")
        for name in TARGET_COLUMNS
    ),
    *(
        ColumnSpec(name, pa.float32(), "quaternion", False, False, "true sensor-to-board rotation")
        for name in QUAT_COLUMNS
    ),
    *(
        ColumnSpec(name, pa.float32(), "quaternion", False, False, "true torso sensor-to-board rotation")
        for name in TORSO_QUAT_COLUMNS
    ),
    ColumnSpec("onset_s", pa.float32(), "time", False, True, "true motion onset (simulated data)"),
    ColumnSpec("motion_end_s", pa.float32(), "time", False, True, "true motion end (simulated data)"),
)

COLUMNS_BY_NAME: dict[str, ColumnSpec] = {spec.name: spec for spec in COLUMNS}
REQUIRED_COLUMNS: tuple[str, ...] = tuple(spec.name for spec in COLUMNS if spec.required)
SPLITS = ("train", "test")


def arrow_schema(names: list[str]) -> pa.Schema:
    """Arrow schema of the given columns, in the canonical order."""
    return pa.schema([(spec.name, spec.type) for spec in COLUMNS if spec.name in set(names)])


def has_torso_band(names: list[str] | tuple[str, ...]) -> bool:
    """Whether a table with these columns carries the torso band (any of its columns)."""
    return not TORSO_COLUMNS.isdisjoint(names)


def schema_version_for(names: list[str] | tuple[str, ...]) -> int:
    """The version a table with these columns is written as: 2 with the torso band, else 1."""
    return SCHEMA_VERSION if has_torso_band(names) else TWO_BAND_SCHEMA_VERSION


def channels_for(names: list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """dataset.json ``channels`` of a table with these columns: the arm's 18, then the torso's 9."""
    return IMU_CHANNELS + TORSO_CHANNELS if has_torso_band(names) else IMU_CHANNELS
