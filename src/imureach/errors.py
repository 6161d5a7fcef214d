"""The project's error family (as scikit-learn's ``sklearn/exceptions.py``).

Every error that imureach raises for bad input, a bad file or an unusable environment derives
from :class:`ImureachError`; its message names the problem and the fix. The ``imureach`` command
prints these (and operating-system errors, with their path) as one ``imureach: error: ...`` line,
and leaves a traceback only for real bugs. Each also derives from the built-in type a caller
would expect (``ValueError`` for bad values), so ``except ValueError`` keeps working.
"""

from __future__ import annotations

import errno
from pathlib import Path


class ImureachError(Exception):
    """Base of the project's own errors: the message names the problem and the fix."""


class InputError(ImureachError, ValueError):
    """A value, option or file content that cannot be used (a bad flag, a malformed file)."""


_OS_FIXES = {
    errno.EACCES: "check its permissions or choose another path",
    errno.EPERM: "check its permissions or choose another path",
    errno.EROFS: "the file system is read-only; choose another path",
    errno.ENOSPC: "the disk is full; free some space or choose another path",
    errno.ENOENT: "check the path",
    errno.ENOTDIR: "a part of the path is a file, not a folder; check the path",
    errno.EISDIR: "it is a folder; name a file",
    errno.EEXIST: "it already exists; choose another path",
}


def os_error_message(error: OSError) -> str:
    """One line for an operating-system error: the path, what went wrong and the fix."""
    if error.filename is None:
        return str(error)
    path = error.filename if error.filename2 is None else f"{error.filename} -> {error.filename2}"
    fix = _OS_FIXES.get(error.errno)
    in_the_way = _file_in_the_way(Path(error.filename)) if error.errno in (errno.EEXIST, errno.ENOTDIR) else None
    if in_the_way is not None:
        return f"{in_the_way}: is a file where a folder is needed; choose another path"
    return f"{path}: {error.strerror or error}" + (f"; {fix}" if fix else "")


def _file_in_the_way(path: Path) -> Path | None:
    """The file among ``path`` and its parents that stands where a folder must be, if any."""
    return next((part for part in reversed((path, *path.parents)) if part.is_file()), None)
