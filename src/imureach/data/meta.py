"""``dataset.json``: what a reader must know to interpret ``episodes.parquet``."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any

from imureach.config import ConfigError, from_dict, to_dict
from imureach.data.board import Board
from imureach.data.schema import FORMAT_NAME, IMU_CHANNELS, SCHEMA_VERSIONS, TWO_BAND_SCHEMA_VERSION, UNITS
from imureach.errors import InputError

# Sample rates a body-worn IMU can have, Hz: below 1 Hz no reach is seen, above 10 kHz no such band exists.
MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 10_000.0


def check_sample_rate(rate: Any, name: str = "sample_rate_hz") -> float:
    """``rate`` as a float when it is a finite rate in Hz from MIN_RATE_HZ to MAX_RATE_HZ; else InputError."""
    plausible = isinstance(rate, (int, float)) and not isinstance(rate, bool) and math.isfinite(rate)
    if not (plausible and MIN_RATE_HZ <= rate <= MAX_RATE_HZ):
        raise InputError(f"{name} is {rate!r} (expected a finite rate in Hz from {MIN_RATE_HZ:g} to "
                         f"{MAX_RATE_HZ:g}, e.g. 60)")
    return float(rate)


BOARD_FRAME = (
    "origin at the centre of the board surface; x to the right as seen by a person facing the "
    "board; z up; y = z cross x, into the board (the person stands at y < 0); column A has the "
    "smallest x, row 0 the smallest z"
)


@dataclass(frozen=True)
class Participant:
    """A person wearing the device. Lengths are joint to joint, in metres."""

    name: str
    upper_arm_m: float
    forearm_m: float
    height_m: float = 1.75
    arm: str = "left"  # the arm wearing the device

    def __post_init__(self) -> None:
        if self.arm not in ("left", "right"):
            raise InputError(f"participant {self.name!r}: arm must be 'left' or 'right', got {self.arm!r}")
        for name in ("upper_arm_m", "forearm_m"):
            value = getattr(self, name)
            if not 0.1 <= value <= 0.6:
                raise InputError(
                    f"participant {self.name!r}: {name} = {value} is not a human segment length "
                    "in metres (expected 0.1 to 0.6, e.g. 0.29)"
                )
        if not 1.0 <= self.height_m <= 2.3:
            raise InputError(f"participant {self.name!r}: height_m = {self.height_m} (expected 1.0 to 2.3 m)")


@dataclass(frozen=True)
class DatasetMeta:
    sample_rate_hz: float
    episode_length: int
    participants: tuple[Participant, ...]
    board: Board = field(default_factory=Board)
    gravity_m_s2: tuple[float, float, float] = (0.0, 0.0, -9.80665)
    magnetic_field_uT: tuple[float, float, float] = (0.0, 0.0, 0.0)
    splits: dict[str, int] = field(default_factory=dict)  # episodes per split
    source: dict[str, Any] = field(default_factory=dict)  # how the data was made (simulator config, device, ...)
    content_hash: str = ""  # "sha256:<hex>" of episodes.parquet
    units: dict[str, str] = field(default_factory=lambda: dict(UNITS))
    channels: tuple[str, ...] = IMU_CHANNELS  # the torso band's 9 follow where the dataset has it
    schema_version: int = TWO_BAND_SCHEMA_VERSION  # the writer sets 2 where the dataset has the torso band
    format: str = FORMAT_NAME
    board_frame: str = BOARD_FRAME
    extra: dict[str, Any] = field(default_factory=dict)  # a writer's own keys: kept, never interpreted

    def __post_init__(self) -> None:
        check_sample_rate(self.sample_rate_hz)
        _check_splits(self.splits)
        for name in ("source", "extra"):
            if not isinstance(getattr(self, name), dict):
                raise InputError(f"{name} is {getattr(self, name)!r} (expected a JSON object, e.g. {{}})")

    @property
    def duration_s(self) -> float:
        return self.episode_length / self.sample_rate_hz

    def participant(self, name: str) -> Participant:
        for participant in self.participants:
            if participant.name == name:
                return participant
        raise KeyError(f"participant {name!r} not in dataset (have {[p.name for p in self.participants]})")

    def replace(self, **changes: Any) -> "DatasetMeta":
        return dataclasses.replace(self, **changes)

    def to_json(self) -> str:
        data = to_dict(self)
        if not self.extra:  # written only when there is something in it
            del data["extra"]
        return json.dumps(data, indent=2, sort_keys=False) + "\n"

    @classmethod
    def from_json(cls, text: str, where: str = "dataset.json") -> "DatasetMeta":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise ConfigError(f"{where}: not valid JSON ({error}); rewrite it or re-create the dataset") from None
        except RecursionError:
            raise ConfigError(f"{where}: JSON nested too deeply to be a dataset's; re-create the dataset") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a JSON object at the top level")
        _check_header(data, where)
        _check_keys(data, where)
        for key in ("sample_rate_hz", "episode_length", "participants"):
            if key not in data:
                raise ConfigError(f"{where}: {key} missing ({_EXAMPLES[key]})")
        try:
            return from_dict(cls, data, where)
        except ValueError as error:  # a dataclass's own validation
            if isinstance(error, ConfigError):
                raise
            raise ConfigError(f"{where}: {error}") from None


_EXAMPLES = {
    "sample_rate_hz": "expected a number, e.g. 60",
    "episode_length": "expected the number of frames per episode, e.g. 120",
    "participants": 'expected a list such as [{"name": "p1", "upper_arm_m": 0.29, "forearm_m": 0.285}]',
}


def _check_splits(splits: Any) -> None:
    counts = isinstance(splits, dict) and all(
        isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in splits.values())
    if not counts:
        raise InputError(f"splits is {splits!r} (expected an object of episodes per split, e.g. "
                         '{"train": 840, "test": 336})')


def _check_keys(data: dict[str, Any], where: str) -> None:
    known = sorted(f.name for f in dataclasses.fields(DatasetMeta))
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; known keys are {known}; a writer's own "
                          'keys go inside "extra" (an object imureach keeps and does not read)')


def _check_header(data: dict[str, Any], where: str) -> None:
    if data.get("format", FORMAT_NAME) != FORMAT_NAME:
        raise ConfigError(f"{where}: format is {data['format']!r}, expected {FORMAT_NAME!r}")
    version = data.get("schema_version")
    if isinstance(version, bool) or version not in SCHEMA_VERSIONS:
        readable = " and ".join(str(v) for v in SCHEMA_VERSIONS)
        raise ConfigError(
            f"{where}: schema_version is {version!r}, this imureach reads versions {readable}; "
            "re-create the dataset with this version or upgrade imureach"
        )
    units = data.get("units", UNITS)
    for quantity, expected in UNITS.items():
        found = units.get(quantity) if isinstance(units, dict) else None
        if found != expected:
            raise ConfigError(
                f"{where}: units.{quantity} is {found!r}, expected {expected!r}; "
                f"convert the {quantity} columns to {expected} and set units.{quantity}"
            )
