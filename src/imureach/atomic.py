"""Write a folder or a file atomically: fill a hidden staging copy beside it, then swap it into place.

An interrupted write leaves the previous folder or file (or none) and no half-written one; a
failure of a folder's final swap puts the previous folder back. A writer killed between the two
renames of a folder's swap leaves the previous copy hidden beside the path: ``recover`` (called
by every write here, and by readers) puts it back.
"""

from __future__ import annotations

import json
import os
import shutil
import threading
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

_active: set[Path] = set()  # staging and retired copies of this process's writes in progress
_lock = threading.Lock()


def write_folder(target: Path, fill: Callable[[Path], T]) -> T:
    """Call ``fill(staging)`` to write the folder's files, then replace ``target`` with it."""
    target.parent.mkdir(parents=True, exist_ok=True)
    recover(target)
    staging = target.parent / f".{target.name}.tmp-{os.getpid()}"
    with _in_progress(staging, _retired(target)), _named_as(staging, target):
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
    recover(target)
    staging = target.with_name(f".{target.name}.tmp-{os.getpid()}")
    with _in_progress(staging), _named_as(staging, target):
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


@contextmanager
def _named_as(staging: Path, target: Path):
    """An OS error on the hidden staging copy is reported with the path the caller asked for."""
    try:
        yield
    except OSError as error:
        if error.filename is None or Path(error.filename) != staging:
            raise
        raise OSError(error.errno, error.strerror, str(target)) from error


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


def recover(target: str | os.PathLike) -> None:
    """Clear what writers killed mid-write left beside ``target``: the previous copy goes back in
    place when ``target`` is missing (the write never finished) and is removed when ``target``
    exists (the write finished); staging copies are removed. Leftovers of writers still running
    are left alone. Best effort: a leftover that cannot be moved stays for the next call."""
    target = Path(target)
    try:
        retired = sorted(_leftovers(target, "old"), key=lambda p: p.stat().st_mtime, reverse=True)
        for old in retired:  # newest first: the copy the killed writer had just moved aside
            if not os.path.lexists(target):
                old.rename(target)
            else:
                _remove(old)
        for staging in _leftovers(target, "tmp"):
            _remove(staging)
    except OSError:
        pass


def _leftovers(target: Path, tag: str) -> list[Path]:
    prefix = f".{target.name}.{tag}-"
    try:
        names = [n for n in os.listdir(target.parent) if n.startswith(prefix)]
    except OSError:  # no parent folder yet, or unreadable: nothing to clear
        return []
    found = []
    for name in names:
        path, pid = target.parent / name, name[len(prefix):]
        with _lock:
            busy = path in _active
        if pid.isdigit() and not busy and (int(pid) == os.getpid() or not _alive(int(pid))):
            found.append(path)
    return found


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


class _in_progress:
    """Marks this process's own staging and retired copies as busy, so ``recover`` in another
    thread leaves them alone."""

    def __init__(self, *paths: Path) -> None:
        self.paths = paths

    def __enter__(self) -> None:
        with _lock:
            _active.update(self.paths)

    def __exit__(self, *_exc) -> None:
        with _lock:
            _active.difference_update(self.paths)


def _retired(target: Path) -> Path:
    return target.parent / f".{target.name}.old-{os.getpid()}"


def _swap(staging: Path, target: Path) -> None:
    if not target.exists():
        staging.rename(target)
        return
    retired = _retired(target)
    target.rename(retired)
    try:
        staging.rename(target)
    except BaseException:
        retired.rename(target)  # put the old folder back
        raise
    shutil.rmtree(retired, ignore_errors=True)
