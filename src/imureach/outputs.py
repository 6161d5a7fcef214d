"""What an existing output path holds, told by its marker file, and the one rule of every writing
command: it replaces only its own kind of output (a folder-replacing command only when asked,
with ``--overwrite``), and never deletes, or writes into, what another command made.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from imureach.atomic import recover
from imureach.errors import InputError


@dataclass(frozen=True)
class Kind:
    """A kind of output folder: recognised by any one of its ``markers`` (paths inside it)."""

    name: str  # "a dataset", "a wrist checkpoint", ...
    markers: tuple[str, ...]
    checkpoint: str | None = None  # checkpoint.json's "kind", for checkpoints


DATASET = Kind("a dataset", ("dataset.json",))
WRIST = Kind("a wrist checkpoint", ("checkpoint.json",), checkpoint="wrist")
TARGET = Kind("a target checkpoint", ("checkpoint.json",), checkpoint="target")
ARMVEC = Kind("an armvec wrist checkpoint", ("checkpoint.json",), checkpoint="armvec")
RECURRENT = Kind("a recurrent target checkpoint", ("checkpoint.json",), checkpoint="recurrent")
POSTERIOR = Kind("a cell-posterior target checkpoint", ("checkpoint.json",), checkpoint="posterior")
RECORDING = Kind("a recording", ("recording.json",))
TUNING = Kind("a tuning folder", ("study.journal", "best.json", "trials"))
TUNING_REPORT = Kind("a tuning report", ("best_trials.json",))
REPORT = Kind("a reproduce report", ("report.md", ".cache"))
RENDEZVOUS = Kind("a rendezvous study", ("distributions.png", "trials.png"))
EVALUATION = Kind("an evaluation", ("results.json",))
DEMO = Kind("a demo folder", ("demo.json", "figures/coverage.png"))
# The most specific first: a report and a rendezvous study also hold a results.json.
KINDS = (DATASET, WRIST, TARGET, ARMVEC, RECURRENT, POSTERIOR, RECORDING, TUNING, TUNING_REPORT, REPORT, RENDEZVOUS,
         DEMO, EVALUATION)


def checkpoint_kind(kind: str) -> Kind:
    """The output kind of a model of ``kind`` ("wrist", "armvec", "target", "recurrent" or "posterior")."""
    return {"wrist": WRIST, "armvec": ARMVEC, "target": TARGET, "recurrent": RECURRENT, "posterior": POSTERIOR}[kind]


def what_is(path: Path) -> Kind | None:
    """The kind of output folder ``path`` is, or None (missing, a file, or not recognised)."""
    if not path.is_dir():
        return None
    for kind in KINDS:
        if any(os.path.lexists(path / marker) for marker in kind.markers):
            if kind.checkpoint is None or _checkpoint_kind(path) == kind.checkpoint:
                return kind
    return None


def _checkpoint_kind(folder: Path) -> str | None:
    try:
        return json.loads((folder / "checkpoint.json").read_text()).get("kind")
    except (OSError, ValueError, AttributeError):
        return None


def _described(path: Path) -> str:
    kind = what_is(path)
    if kind is not None:
        return f"{kind.name} ({'/'.join(m for m in kind.markers if os.path.lexists(path / m))})"
    if (path / "checkpoint.json").exists():
        return "a checkpoint of unknown kind (checkpoint.json)"
    n = len(os.listdir(path))
    return f"other files ({n} {'entry' if n == 1 else 'entries'})"


def check_replace(path: Path, kind: Kind, overwrite: bool, option: str = "--out", command: str = "") -> None:
    """Before a command replaces folder ``path`` with a new ``kind``: missing or empty is fine, the
    same kind needs ``overwrite``, anything else is refused (nothing is deleted)."""
    path = Path(path)
    recover(path)
    who = f"{command} " if command else ""
    if os.path.lexists(path) and not path.is_dir():
        raise InputError(f"{path}: exists and is a file, not {kind.name}; {who}{option} names a folder to write: "
                         f"choose another path")
    if not path.exists() or not os.listdir(path):
        return
    if what_is(path) == kind:
        if not overwrite:
            raise InputError(f"{path}: already exists ({kind.name}); choose another folder, or pass --overwrite "
                             "to replace it")
        return
    raise InputError(f"{path}: holds {_described(path)}, which {who}would replace with {kind.name}; choose "
                     f"another {option} (a new or empty folder, or {kind.name} to replace with --overwrite)")


def check_into(path: Path, kind: Kind, option: str = "--out", command: str = "", strict: bool = False) -> None:
    """Before a command writes its files into folder ``path``: missing, empty or ``kind`` is fine;
    a file, or another command's output, is refused; with ``strict`` an unrecognised folder too."""
    path = Path(path)
    recover(path)
    who = f"{command} " if command else ""
    if os.path.lexists(path) and not path.is_dir():
        raise InputError(f"{path}: exists and is a file; {who}{option} names the folder for {kind.name}: choose "
                         "another path")
    if not path.exists() or not os.listdir(path):
        return
    found = what_is(path)
    if found == kind or (found is None and not strict and not (path / "checkpoint.json").exists()):
        return
    raise InputError(f"{path}: holds {_described(path)}, not {kind.name}; {who}would write into it: choose "
                     f"another {option} (a new or empty folder, or {kind.name})")
