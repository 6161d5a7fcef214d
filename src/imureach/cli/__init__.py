"""The ``imureach`` command: thin argument parsing over library functions."""

from __future__ import annotations

import argparse
import gc
import sys

from imureach.cli import calibrate, data, models, realtime, record, robot, study, tune, view
from imureach.errors import ImureachError, os_error_message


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


# extensions that count their objects at exit and warn of any the last collection left (nanobind)
LEAK_COUNTING = ("roboticstoolbox",)


def run() -> None:
    """The console script: ``main``, then exit. Freezing the heap first spares the interpreter's
    last garbage collection the ~300,000 objects torch loads (1-2 s at every exit); files and
    streams are closed by then, and exit handlers still run. Not where a LEAK_COUNTING extension
    was loaded: the objects left uncollected would be reported as leaks at exit."""
    code = main()
    if not any(name in sys.modules for name in LEAK_COUNTING):
        gc.freeze()
    sys.exit(code)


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
    view.add_commands(commands)
    calibrate.add_commands(commands)
    return parser


if __name__ == "__main__":
    sys.exit(main())
