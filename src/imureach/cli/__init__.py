"""The ``imureach`` command: thin argument parsing over library functions."""

from __future__ import annotations

import argparse
import sys

import errno
from pathlib import Path

from imureach.cli import data, models, realtime, record, robot, study, tune
from imureach.errors import ImureachError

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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.command_line = "imureach " + " ".join(sys.argv[1:] if argv is None else argv)  # for reports
    if not hasattr(args, "run"):
        parser.print_help()
        return 2
    try:
        return args.run(args) or 0
    except ImureachError as error:  # bad input: one line; real bugs keep their traceback
        print(f"imureach: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"imureach: error: {os_error_message(error)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("imureach: interrupted", file=sys.stderr)
        return 130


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


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="imureach", description=__doc__)
    commands = parser.add_subparsers(title="commands", metavar="COMMAND")
    data.add_commands(commands)
    models.add_commands(commands)
    study.add_commands(commands)
    realtime.add_commands(commands)
    robot.add_commands(commands)
    tune.add_commands(commands)
    record.add_commands(commands)
    return parser


if __name__ == "__main__":
    sys.exit(main())
