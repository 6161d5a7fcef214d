"""The participant profile: one person's correction to one wrist model, as a versioned JSON file
(docs/calibration.md).

The correction lives where the model's error lives. A wrist model that keeps the shoulder apart
(kind ``armvec``) sees the arm vector and cannot see where the person stands: its correction is
the shoulder's place (``space`` "shoulder"), given to the model in place of its own estimate. Any
other wrist model gets a 3-D offset added to its wrist estimates and target predictions
(``space`` "offset"). A profile names the model it was fitted for by its ``model_hash`` and is
refused for any other model, and for another participant than the one named.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from imureach.atomic import write_json
from imureach.errors import InputError
from imureach.models.body import check_body
from imureach.models.checkpoint import Checkpoint
from imureach.models.registry import WRIST, model_kind
from imureach.textfile import read_json

SCHEMA = "imureach.profile/2"
READABLE = ("imureach.profile/1", SCHEMA)  # a /1 profile has no touch_slope nor touched_m: none
SPACES = ("shoulder", "offset")
DEFAULT_SPACE = "offset"
BODY_SOURCES = (None, "measured", "touches")


class ProfileError(InputError):
    """A profile that is damaged, or meant for another model or person; the message names the fix."""


@dataclass(frozen=True)
class Touch:
    """One calibration touch: the prompted cell, where the wrist must have been (the label) and
    what the model's correction implies from it; positions (3,) m, board frame."""

    cell: str
    label_m: tuple[float, float, float]
    implied_m: tuple[float, float, float]  # the shoulder (space "shoulder") or the offset this touch implies
    used: bool  # False: left out as an outlier


@dataclass(frozen=True)
class Profile:
    participant: str
    model_hash: str  # the wrist model's (imureach.models.checkpoint)
    wrist_kind: str
    space: str  # "shoulder" | "offset"
    value_m: tuple[float, float, float] | None  # the correction, m, board frame; None: none yet
    body_m: tuple[float, float, float] | None = None  # height, upper arm, forearm, for body inputs
    touches: tuple[Touch, ...] = ()
    hand_depth_m: float = 0.045  # the wrist in front of the touched board point
    # the arm vector's scale: the person's arm (upper arm + forearm) over the model's training arm
    # (an armvec model, from body_m); 1: none
    arm_scale: float = 1.0
    # where body_m came from: "measured" (the person's measures), "touches" (the arm's scale fitted
    # from calibration touches, the height where their correction puts the shoulder); None: no body
    body_source: str | None = None
    # where touches or hand-overs measured the correction with the arm vector scaled by the model's
    # touch slope too (an armvec model that records it): that slope, which the stream applies with the
    # correction (streamed_arm_scale); None: not so measured (measures alone, or another model)
    touch_slope: float | None = None
    # the correction the touches measured in the stance they were made in; value_m is the person's,
    # in every stance (calibration.fit.person_from_stance); None: no such touches
    touched_m: tuple[float, float, float] | None = None
    contacts: int = 0  # hand-overs that updated it (online self-calibration)
    rejected_contacts: int = 0  # hand-overs left out as outliers
    updated_unix_s: float = field(default_factory=time.time)

    def __post_init__(self) -> None:
        if self.space not in SPACES:
            raise ProfileError(f"profile space must be one of {', '.join(SPACES)}, got {self.space!r}")
        if self.value_m is not None and not (len(self.value_m) == 3 and np.isfinite(self.value_m).all()):
            raise ProfileError(f"profile value_m must be three finite numbers in m, got {self.value_m!r}")
        if self.body_source not in BODY_SOURCES:
            raise ProfileError(f"profile body_source must be one of measured, touches or null, "
                               f"got {self.body_source!r}")
        if not 0.5 <= self.arm_scale <= 2.0:
            raise ProfileError(f"profile arm_scale must be 0.5 to 2 (their arm over the model's), "
                               f"got {self.arm_scale!r}")
        if self.touch_slope is not None and not 0.5 <= self.touch_slope <= 2.0:
            raise ProfileError(f"profile touch_slope must be 0.5 to 2 (the model's touch slope) or null, "
                               f"got {self.touch_slope!r}")
        if self.touched_m is not None and not (len(self.touched_m) == 3 and np.isfinite(self.touched_m).all()):
            raise ProfileError(f"profile touched_m must be three finite numbers in m or null, got {self.touched_m!r}")

    @property
    def streamed_arm_scale(self) -> float:
        """The arm vector's scale a stream runs this profile's correction with: the person's arm
        scale, times the touch slope where touches measured the correction with it."""
        return sloped_scale(self.arm_scale, self.touch_slope)


def sloped_scale(arm_scale: float, slope: float | None) -> float:
    """The arm vector's scale for a correction a touch or hand-over measures: the person's arm scale
    times the model's touch slope (None: none), kept within 0.5 to 2."""
    return float(np.clip(arm_scale * (slope or 1.0), 0.5, 2.0))


def space_for(wrist: Checkpoint, space: str | None = None) -> str:
    """Where a wrist model's correction lives: ``space`` if the model takes it ("offset" every model
    does; "shoulder" needs a model with a shoulder input), by default DEFAULT_SPACE."""
    space = space or DEFAULT_SPACE
    if space not in SPACES:
        raise ProfileError(f"correction space must be one of {', '.join(SPACES)}, got {space!r}")
    if space == "shoulder" and not model_kind(wrist.kind).takes_shoulder:
        raise ProfileError(f"a shoulder correction needs a wrist model that keeps the shoulder separate (kind "
                           f"armvec), not {wrist.kind!r}; use the offset correction")
    return space


def wrist_of(checkpoint: Checkpoint) -> Checkpoint:
    """The wrist model a checkpoint runs (itself, or the one a target model holds)."""
    wrist = checkpoint if checkpoint.family == WRIST else checkpoint.wrist
    if wrist is None:
        raise ProfileError(f"{checkpoint.path}: a plain LSTM has no wrist model to calibrate; use LSTM-Pos or a "
                           "wrist checkpoint")
    return wrist


def check_profile(profile: Profile, checkpoint: Checkpoint, participant: str | None = None,
                  where: str = "the profile") -> None:
    """Refuse a profile fitted for another wrist model, or for another person than ``participant``."""
    wrist = wrist_of(checkpoint)
    if profile.model_hash != wrist.model_hash:
        raise ProfileError(f"{where} was fitted for another wrist model ({profile.model_hash[:19]}...), not "
                           f"{wrist.path} ({wrist.model_hash[:19]}...); calibrate again with this model "
                           "(`imureach calibrate --model ...`)")
    space_for(wrist, profile.space)  # a shoulder correction for a model without a shoulder input is refused
    if participant is not None and participant != profile.participant:
        raise ProfileError(f"{where} is {profile.participant!r}'s, not {participant!r}'s; use their own profile "
                           "or calibrate them (`imureach calibrate --participant NAME`)")


def to_json(profile: Profile) -> dict:
    return {
        "schema": SCHEMA, "participant": profile.participant, "model_hash": profile.model_hash,
        "wrist_kind": profile.wrist_kind, "space": profile.space, "value_m": _list(profile.value_m),
        "body_m": _list(profile.body_m), "body_source": profile.body_source,
        "hand_depth_m": profile.hand_depth_m, "arm_scale": profile.arm_scale,
        "touch_slope": profile.touch_slope, "touched_m": _list(profile.touched_m),
        "touches": [{"cell": t.cell, "label_m": _list(t.label_m), "implied_m": _list(t.implied_m), "used": t.used}
                    for t in profile.touches],
        "contacts": profile.contacts, "rejected_contacts": profile.rejected_contacts,
        "updated_unix_s": round(profile.updated_unix_s, 3),
    }


def _list(values) -> list[float] | None:
    return None if values is None else [round(float(v), 6) for v in values]


def write_profile(profile: Profile, path: str | Path) -> Path:
    """Atomically: a crash mid-write leaves the previous profile."""
    return write_json(Path(path), to_json(profile))


FIX = "calibrate again (`imureach calibrate`) or restore the file"


def read_profile(path: str | Path) -> Profile:
    path = Path(path)
    if not path.is_file():
        raise ProfileError(f"{path}: no profile there; write one with `imureach calibrate --out {path}`")
    data = read_json(path, FIX, ProfileError)
    if not isinstance(data, dict) or data.get("schema") not in READABLE:
        found = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise ProfileError(f"{path}: not a participant profile (schema {found!r}, expected {SCHEMA!r} or an "
                           f"earlier {READABLE[0]!r}); {FIX}")
    try:
        return Profile(
            participant=_text(data, "participant"), model_hash=_text(data, "model_hash"),
            wrist_kind=_text(data, "wrist_kind"), space=_text(data, "space"),
            value_m=_xyz(data.get("value_m"), "value_m"), body_m=_body(data.get("body_m")),
            body_source=data.get("body_source"),
            touches=tuple(_touch(t) for t in _items(data.get("touches", []), "touches")),
            hand_depth_m=_number(data.get("hand_depth_m", 0.045), "hand_depth_m"),
            arm_scale=_number(data.get("arm_scale", 1.0), "arm_scale"),
            touch_slope=None if data.get("touch_slope") is None else _number(data["touch_slope"], "touch_slope"),
            touched_m=_xyz(data.get("touched_m"), "touched_m"),
            contacts=_count(data.get("contacts", 0), "contacts"),
            rejected_contacts=_count(data.get("rejected_contacts", 0), "rejected_contacts"),
            updated_unix_s=_number(data.get("updated_unix_s", 0.0), "updated_unix_s"),
        )
    except ProfileError as problem:
        raise ProfileError(f"{path}: {problem}") from None


def _text(data: dict, key: str) -> str:
    value = data.get(key)
    if not isinstance(value, str) or not value:
        raise ProfileError(f"{key} must be a non-empty string, got {value!r}; {FIX}")
    return value


def _number(value, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ProfileError(f"{key} must be a finite number, got {value!r}; {FIX}")
    return float(value)


def _count(value, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ProfileError(f"{key} must be a count (an integer >= 0), got {value!r}; {FIX}")
    return value


def _xyz(value, key: str) -> tuple[float, float, float] | None:
    if value is None:
        return None
    if not isinstance(value, list) or len(value) != 3:
        raise ProfileError(f"{key} must be three numbers in m (x, y, z, board frame) or null, got {value!r}; {FIX}")
    return tuple(_number(v, key) for v in value)


def _body(value) -> tuple[float, float, float] | None:
    if value is None:
        return None
    try:
        return tuple(float(v) for v in check_body(value, "body_m"))
    except InputError as problem:
        raise ProfileError(str(problem)) from None


def _items(value, key: str) -> list:
    if not isinstance(value, list):
        raise ProfileError(f"{key} must be a list, got {type(value).__name__}; {FIX}")
    return value


def _touch(item) -> Touch:
    if not isinstance(item, dict):
        raise ProfileError(f"each touch must be an object, got {item!r}; {FIX}")
    used = item.get("used", True)
    if not isinstance(used, bool):
        raise ProfileError(f"a touch's used must be true or false, got {used!r}; {FIX}")
    label, implied = _xyz(item.get("label_m"), "label_m"), _xyz(item.get("implied_m"), "implied_m")
    if label is None or implied is None:
        raise ProfileError(f"a touch needs its label_m and implied_m, got {item!r}; {FIX}")
    return Touch(_text(item, "cell"), label, implied, used)
