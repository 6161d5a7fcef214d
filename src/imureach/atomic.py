"""Write a folder or a file atomically: fill a hidden staging copy beside it, then swap it into place.

An interrupted write leaves the previous folder or file (or none) and no half-written one; a
failure of a folder's final swap puts the previous folder back.
"""

from __future__ import annotations

import json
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


def write_file(target: Path, fill: Callable[[Path], T], sync: bool = False) -> T:
    """Call ``fill(staging)`` to write the file, then rename it onto ``target``. With ``sync``
    the file and its folder are synced first, so the write survives a power cut too."""
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = target.with_name(f".{target.name}.tmp-{os.getpid()}")
    try:
        result = fill(staging)
        if sync:
            with open(staging, "rb") as handle:
                os.fsync(handle.fileno())
        os.replace(staging, target)
    except BaseException:
        staging.unlink(missing_ok=True)
        raise
    if sync:
        sync_folder(target.parent)
    return result


def write_json(target: Path, data, indent: int = 1) -> Path:
    """``data`` as a JSON file, written atomically."""
    write_file(target, lambda staging: staging.write_text(json.dumps(data, indent=indent) + "\n"))
    return target


def sync_folder(folder: Path) -> None:
    """Make a rename or a new file in ``folder`` durable."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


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
