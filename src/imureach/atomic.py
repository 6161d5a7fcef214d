"""Write a folder atomically: fill a hidden staging folder beside it, then swap it into place.

An interrupted write leaves the previous folder (or none) and no half-written one; a failure of
the final swap puts the previous folder back.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")


def write_folder(target: Path, fill: Callable[[Path], T]) -> T:
    """Call ``fill(staging)`` to write the folder's files, then replace ``target`` with it."""
    target.parent.mkdir(parents=True, exist_ok=True)
    for leftover in target.parent.glob(f".{target.name}.tmp-*"):  # from an interrupted earlier write
        shutil.rmtree(leftover, ignore_errors=True)
    staging = target.parent / f".{target.name}.tmp-{os.getpid()}"
    staging.mkdir()
    try:
        result = fill(staging)
        _swap(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return result


def _swap(staging: Path, target: Path) -> None:
    if not target.exists():
        staging.rename(target)
        return
    retired = target.parent / f".{target.name}.old-{os.getpid()}"
    target.rename(retired)
    try:
        staging.rename(target)
    except BaseException:
        retired.rename(target)  # put the old folder back
        raise
    shutil.rmtree(retired, ignore_errors=True)
