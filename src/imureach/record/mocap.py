"""Motion-capture exports: the generic CSV layout and OptiTrack Motive's CSV export (docs/recording.md).

Both give the shoulder, elbow and wrist markers over time, in the board frame (m). A file in the
lab's frame carries the board's pose: Motive as a rigid body (default name ``board``, pivot at the
board centre, axes along the board frame's), the generic layout as ``board_*`` columns.

Where the person wore the torso band, a take may also track the torso: a rigid body on the
sternum (Motive, default name ``torso``), or ``torso_q*`` columns (generic), its rotation to the
lab's frame (to the board's, without a board pose). Defined with its axes along the band's (as
Motive's rigid body is defined from markers on the band's case), it is the band's true rotation,
the dataset's ``torso_quat_*``.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from imureach.data.schema import MARKERS
from imureach.errors import InputError

GENERIC_TIME = "time_s"
BOARD_POSE_COLUMNS = ("board_qw", "board_qx", "board_qy", "board_qz", "board_x", "board_y", "board_z")
TORSO_COLUMNS = ("torso_qw", "torso_qx", "torso_qy", "torso_qz")
MOTIVE_UNITS = {"Meters": 1.0, "Centimeters": 0.01, "Millimeters": 0.001}


@dataclass(frozen=True)
class MocapTake:
    """One take: (N,) times (s, the mocap system's clock, from the take's start) and per marker
    (N, 3) positions (m, board frame; NaN where the marker was not seen)."""

    time_s: np.ndarray
    markers: dict[str, np.ndarray]
    source: str
    start_unix_s: float | None = None  # the mocap computer's clock at the take's start, if the file says
    # (N, 4) w, x, y, z: the torso rigid body's rotation to the board frame (NaN where unseen); None: untracked
    torso_quat: np.ndarray | None = None

    @property
    def rate_hz(self) -> float:
        return float(1.0 / np.median(np.diff(self.time_s)))


@dataclass(frozen=True)
class MarkerNames:
    """Which names in the export are the shoulder, elbow and wrist markers."""

    shoulder: str = "shoulder"
    elbow: str = "elbow"
    wrist: str = "wrist"
    board_body: str | None = "board"  # Motive rigid body giving the board's pose; None: already in the board frame
    torso_body: str = "torso"  # Motive rigid body on the sternum, read where the take has it
    torso_required: bool = False  # named by the user: a take without it is refused

    @classmethod
    def parse(cls, text: str | None, board_body: str | None = "board", torso_body: str | None = None
              ) -> "MarkerNames":
        """From ``shoulder=LSHO,elbow=LELB,wrist=LWRA`` (any subset); ``torso_body``: the torso's
        rigid body, which the take must then have (None: ``torso`` where the take has one)."""
        names: dict[str, str] = {}
        for item in filter(None, (text or "").split(",")):
            key, _, value = item.partition("=")
            if key not in MARKERS or not value:
                raise InputError(f"--markers: {item!r} is not MARKER=NAME with MARKER one of {', '.join(MARKERS)} "
                                 "(e.g. wrist=LWRA)")
            names[key] = value
        torso = {} if torso_body is None else {"torso_body": torso_body, "torso_required": True}
        return cls(**names, board_body=board_body, **torso)


def read_mocap(path: str | Path, names: MarkerNames = MarkerNames()) -> MocapTake:
    """Read a generic or Motive CSV export (told apart by its first line)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"motion-capture file {path} not found")
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            rows = list(csv.reader(handle))
    except UnicodeDecodeError as error:
        raise InputError(f"{path}: not UTF-8 text (byte {error.start} cannot be read); export the take again as "
                         "CSV") from None
    except csv.Error as error:
        raise InputError(f"{path}: not a CSV file ({error}); export the take again as CSV") from None
    if rows and rows[0] and rows[0][0] == "Format Version":
        return _read_motive(rows, path, names)
    return _read_generic(rows, path)


# --- generic ---------------------------------------------------------------------------------


def generic_columns(with_board_pose: bool = False) -> list[str]:
    columns = [GENERIC_TIME] + [f"{m}_{a}" for m in MARKERS for a in "xyz"]
    return columns + list(BOARD_POSE_COLUMNS) if with_board_pose else columns


def _read_generic(rows: list[list[str]], path: Path) -> MocapTake:
    rows = [r for r in rows if r and not r[0].startswith("#")]
    if not rows:
        raise InputError(f"{path}: empty motion-capture file")
    header, body = rows[0], rows[1:]
    if not body:
        raise InputError(f"{path}: a header and no frames; export the take again with its frames")
    missing = [c for c in generic_columns() if c not in header]
    if missing:
        raise InputError(f"{path}: columns {', '.join(missing)} missing; the generic layout is "
                         f"{','.join(generic_columns())} (m, board frame), plus {','.join(BOARD_POSE_COLUMNS)} "
                         "when the markers are in the lab's frame, or a Motive CSV export")
    table = _numbers([[r[header.index(c)] if header.index(c) < len(r) else "" for c in header] for r in body], path, 2)
    column = {name: table[:, i] for i, name in enumerate(header)}
    markers = {m: np.stack([column[f"{m}_{a}"] for a in "xyz"], axis=1) for m in MARKERS}
    partial = [c for c in BOARD_POSE_COLUMNS if c not in column]
    if 0 < len(partial) < len(BOARD_POSE_COLUMNS):
        raise InputError(f"{path}: board pose columns {', '.join(partial)} missing (give all of "
                         f"{','.join(BOARD_POSE_COLUMNS)} for markers in the lab's frame, or none)")
    torso = _generic_torso(column, path)
    if not partial:
        rotation, translation = _board_pose(np.stack([column[c] for c in BOARD_POSE_COLUMNS], axis=1), path)
        markers = {m: (p - translation) @ rotation for m, p in markers.items()}
        torso = None if torso is None else to_board(torso, rotation)
    return _checked(MocapTake(column[GENERIC_TIME], markers, path.name, torso_quat=torso), path)


def _generic_torso(column: dict[str, np.ndarray], path: Path) -> np.ndarray | None:
    """(N, 4) w, x, y, z of the ``torso_q*`` columns, or None where the file has none."""
    present = [c for c in TORSO_COLUMNS if c in column]
    if not present:
        return None
    if len(present) < len(TORSO_COLUMNS):
        missing = [c for c in TORSO_COLUMNS if c not in column]
        raise InputError(f"{path}: torso rotation columns {', '.join(missing)} missing (give all of "
                         f"{','.join(TORSO_COLUMNS)} for a tracked torso, or none)")
    return np.stack([column[c] for c in TORSO_COLUMNS], axis=1)


def write_generic(take: MocapTake, path: Path, board_pose: np.ndarray | None = None) -> None:
    """Write ``take`` in the generic layout; with ``board_pose`` ((N, 7) qw qx qy qz x y z, the
    board in the lab frame) the markers are written in the lab frame."""
    markers = take.markers
    if board_pose is not None:
        rotations = quat_to_matrix(board_pose[:, :4])
        markers = {m: np.einsum("nij,nj->ni", rotations, p) + board_pose[:, 4:] for m, p in markers.items()}
    columns = [take.time_s] + [markers[m][:, i] for m in MARKERS for i in range(3)]
    if board_pose is not None:
        columns += [board_pose[:, i] for i in range(7)]
    header = generic_columns(board_pose is not None)
    if take.torso_quat is not None:
        torso = take.torso_quat if board_pose is None else to_lab(take.torso_quat, board_pose)
        columns += [torso[:, i] for i in range(4)]
        header += list(TORSO_COLUMNS)
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for row in np.stack(columns, axis=1):
            writer.writerow(["" if math.isnan(v) else f"{v:.6f}" for v in row])


# --- OptiTrack Motive --------------------------------------------------------------------------
# Motive's CSV export (format 1.2x): line 1 the take's settings as key, value pairs; line 2 empty;
# lines 3-7 column headers: type (Rigid Body, Rigid Body Marker, Marker), name, ID, quantity
# (Rotation, Position, Mean Marker Error...), axis (X Y Z W); then one line per frame starting
# with the frame number and its time in seconds. Occluded values are empty.


def _read_motive(rows: list[list[str]], path: Path, names: MarkerNames) -> MocapTake:
    settings = dict(zip(rows[0][::2], rows[0][1::2]))
    if len(rows) < 8:
        raise InputError(f"{path}: a Motive export needs 7 header lines and frames; this one has {len(rows)} lines")
    if settings.get("Rotation Type", "Quaternion") != "Quaternion":
        raise InputError(f"{path}: rotations are {settings['Rotation Type']!r}; export again with Rotation Type "
                         "'Quaternion'")
    units = settings.get("Length Units", "Meters")
    if units not in MOTIVE_UNITS:
        raise InputError(f"{path}: Length Units {units!r} not understood (expected one of {', '.join(MOTIVE_UNITS)})")
    width = max(2, *(len(row) for row in rows[2:7]))  # a frame's number and time, then the header's columns
    kinds, labels, quantities, axes = (rows[i] + [""] * (width - len(rows[i])) for i in (2, 3, 5, 6))
    table = _numbers(rows[7:], path, 8, width)
    scale = MOTIVE_UNITS[units]

    def columns(label: str, kind_prefix: str, quantity: str, want: str) -> np.ndarray:
        found = {axes[i]: i for i in range(len(labels))
                 if _same_name(labels[i], label) and kinds[i].startswith(kind_prefix) and quantities[i] == quantity}
        if any(a not in found for a in want):
            have = sorted({labels[i] for i in range(2, len(labels)) if kinds[i].startswith(kind_prefix)})
            raise InputError(f"{path}: no {kind_prefix.lower()} {label!r} with {quantity} {'/'.join(want)} "
                             f"(have {', '.join(have) or 'none'}); name it with --markers or --board-body")
        return table[:, [found[a] for a in want]]

    markers = {m: columns(getattr(names, m), "Marker", "Position", "XYZ") * scale for m in MARKERS}
    tracked = any(_same_name(label, names.torso_body) and kind.startswith("Rigid Body")
                  for label, kind in zip(labels, kinds))
    torso = columns(names.torso_body, "Rigid Body", "Rotation", "WXYZ") if tracked or names.torso_required else None
    if names.board_body is not None:
        pose = np.concatenate([columns(names.board_body, "Rigid Body", "Rotation", "WXYZ"),
                               columns(names.board_body, "Rigid Body", "Position", "XYZ") * scale], axis=1)
        rotation, translation = _board_pose(pose, path)
        markers = {m: (p - translation) @ rotation for m, p in markers.items()}
        torso = None if torso is None else to_board(torso, rotation)
    start = _motive_start(settings.get("Capture Start Time"))
    return _checked(MocapTake(table[:, 1], markers, path.name, start, torso), path)


def _same_name(label: str, wanted: str) -> bool:
    """Motive qualifies marker names by their asset (``Skeleton:LWRA``); either form matches."""
    return label == wanted or label.rsplit(":", 1)[-1] == wanted


def _motive_start(text: str | None) -> float | None:
    """Motive writes e.g. ``2026-12-14 07.12.03.511 PM`` (local time of the mocap computer)."""
    import datetime

    if not text:
        return None
    for pattern in ("%Y-%m-%d %I.%M.%S.%f %p", "%Y-%m-%d %H.%M.%S.%f"):
        try:
            return datetime.datetime.strptime(text, pattern).timestamp()
        except ValueError:
            continue
    return None


def motive_start_text(unix_s: float) -> str:
    import datetime

    moment = datetime.datetime.fromtimestamp(unix_s)
    return moment.strftime("%Y-%m-%d %I.%M.%S.") + f"{moment.microsecond // 1000:03d} " + moment.strftime("%p")


def write_motive(take: MocapTake, path: Path, board_pose: np.ndarray, names: MarkerNames = MarkerNames(),
                 units: str = "Meters") -> None:
    """Write ``take`` as a Motive 1.23 export: markers in the lab frame given by ``board_pose``
    ((N, 7) qw qx qy qz x y z of the board rigid body in the lab frame, m)."""
    scale = 1.0 / MOTIVE_UNITS[units]
    rotations = quat_to_matrix(board_pose[:, :4])
    lab = {m: (np.einsum("nij,nj->ni", rotations, p) + board_pose[:, 4:]) * scale for m, p in take.markers.items()}
    settings = ["Format Version", "1.23", "Take Name", path.stem, "Capture Frame Rate", f"{take.rate_hz:.6f}",
                "Export Frame Rate", f"{take.rate_hz:.6f}", "Capture Start Time",
                motive_start_text(take.start_unix_s or 0.0), "Total Exported Frames", str(len(take.time_s)),
                "Rotation Type", "Quaternion", "Length Units", units, "Coordinate Space", "Global"]
    body = names.board_body or "board"
    kinds = ["", ""] + ["Rigid Body"] * 7 + ["Marker"] * 9
    labels = ["", ""] + [body] * 7 + [getattr(names, m) for m in MARKERS for _ in range(3)]
    ids = ["", ""] + ["1"] * 7 + [f"{i + 1}" for i in range(len(MARKERS)) for _ in range(3)]
    quantities = ["", ""] + ["Rotation"] * 4 + ["Position"] * 3 + ["Position"] * 9
    axes = ["Frame", "Time (Seconds)", "X", "Y", "Z", "W", "X", "Y", "Z"] + ["X", "Y", "Z"] * 3
    pose = np.concatenate([board_pose[:, [1, 2, 3, 0]], board_pose[:, 4:] * scale], axis=1)  # Motive: X Y Z W
    blocks = [pose] + [lab[m] for m in MARKERS]
    if take.torso_quat is not None:  # the torso's rigid body: its rotation in the lab frame, X Y Z W
        kinds, labels, ids = kinds + ["Rigid Body"] * 4, labels + [names.torso_body] * 4, ids + ["2"] * 4
        quantities, axes = quantities + ["Rotation"] * 4, axes + ["X", "Y", "Z", "W"]
        blocks.append(to_lab(take.torso_quat, board_pose)[:, [1, 2, 3, 0]])
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        for row in (settings, [], kinds, labels, ids, quantities, axes):
            writer.writerow(row)
        values = np.concatenate(blocks, axis=1)
        for frame, (t, row) in enumerate(zip(take.time_s, values)):
            writer.writerow([frame, f"{t:.6f}"] + ["" if math.isnan(v) else f"{v:.6f}" for v in row])


# --- shared ----------------------------------------------------------------------------------


def quat_to_matrix(wxyz: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations of (..., 4) quaternions, scalar first."""
    wxyz = np.asarray(wxyz, dtype=float)
    return Rotation.from_quat(wxyz.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape(wxyz.shape[:-1] + (3, 3))


def continuous(wxyz: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions, each the sign of the one seen before it nearest to it (q and -q are one
    rotation): linear interpolation between neighbours then stays on the short arc."""
    out = np.array(wxyz, dtype=np.float64)
    previous = None
    for k in np.flatnonzero(~np.isnan(out).any(axis=1)):
        if previous is not None and out[k] @ previous < 0:
            out[k] = -out[k]
        previous = out[k]
    return out


def to_board(lab_wxyz: np.ndarray, board_rotation: np.ndarray) -> np.ndarray:
    """(N, 4) w, x, y, z: rotations to the lab frame as rotations to the board frame (``board_rotation``:
    (3, 3), the board's axes in the lab frame); NaN rows stay NaN."""
    out = np.full(np.shape(lab_wxyz), np.nan)
    seen = ~np.isnan(lab_wxyz).any(axis=1)
    if seen.any():
        lab = Rotation.from_quat(lab_wxyz[seen][:, [1, 2, 3, 0]])
        out[seen] = (Rotation.from_matrix(board_rotation).inv() * lab).as_quat()[:, [3, 0, 1, 2]]
    return out


def to_lab(board_wxyz: np.ndarray, board_pose: np.ndarray) -> np.ndarray:
    """(N, 4) w, x, y, z: rotations to the board frame as rotations to the lab frame, the board's pose
    per frame ((N, 7) qw qx qy qz x y z); NaN rows stay NaN."""
    out = np.full(np.shape(board_wxyz), np.nan)
    seen = ~np.isnan(board_wxyz).any(axis=1)
    if seen.any():
        board = Rotation.from_quat(board_pose[seen][:, [1, 2, 3, 0]])
        out[seen] = (board * Rotation.from_quat(board_wxyz[seen][:, [1, 2, 3, 0]])).as_quat()[:, [3, 0, 1, 2]]
    return out


def _numbers(rows: list[list[str]], path: Path, first_line: int, width: int = 0) -> np.ndarray:
    """(len(rows), at least ``width``) floats; empty cells and short rows are NaN."""
    width = max(width, *(len(r) for r in rows)) if rows else width
    table = np.full((len(rows), width), np.nan)
    for i, row in enumerate(rows):
        for j, text in enumerate(row):
            if text.strip():
                try:
                    table[i, j] = float(text)
                except ValueError:
                    raise InputError(f"{path}:{first_line + i}: {text!r} is not a number") from None
    return table


def _board_pose(pose: np.ndarray, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) rotation and (3,) translation of the board in the lab frame: the median of the
    frames where the board was seen (it does not move)."""
    seen = pose[~np.isnan(pose).any(axis=1)]
    if not len(seen):
        raise InputError(f"{path}: the board's pose is never given; track the board rigid body in the take")
    quats = seen[:, :4] * np.sign(seen[:, :1] + 1e-12)  # one hemisphere, so the median is meaningful
    quat = np.median(quats, axis=0)
    return quat_to_matrix(quat / np.linalg.norm(quat)), np.median(seen[:, 4:], axis=0)


def _checked(take: MocapTake, path: Path) -> MocapTake:
    time_s = take.time_s
    if len(time_s) < 2 or np.isnan(time_s).any() or (np.diff(time_s) <= 0).any():
        raise InputError(f"{path}: times must be present and increase from frame to frame")
    wrist = take.markers["wrist"]
    seen = wrist[~np.isnan(wrist).any(axis=1)]
    if not len(seen):
        raise InputError(f"{path}: the wrist marker is never seen")
    if np.abs(seen).max() > 20.0:
        raise InputError(f"{path}: wrist positions up to {np.abs(seen).max():.0f} m from the board; the generic "
                         "layout is in metres (convert from millimetres by dividing by 1000)")
    return take
