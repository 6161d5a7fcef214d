"""`imureach reproduce` and `imureach demo`."""

from __future__ import annotations

import argparse
from pathlib import Path


def _add_reproduce(commands) -> None:
    p = commands.add_parser("reproduce", help="the paper's whole study, as a report (tables, figures, paper values)")
    p.add_argument("--profile", default="quick",
                   help="tiny (about a minute, a smoke run), quick (minutes) or full (the paper's protocol)")
    p.add_argument("--out", type=Path, default=Path("report"), help="report folder (default report)")
    p.add_argument("--data", type=Path, help="dataset folder (default: simulate the profile's dataset)")
    p.add_argument("--seeds", type=int, help="repeat every run with seeds 0 .. N-1 (default: the profile's: "
                                               "3, tiny 1)")
    p.add_argument("--wrist-threshold", choices=("absolute", "baseline"),
                   help="the wrist curriculum's threshold: the profile's absolute one (default; 58 mm on full) or "
                        "baseline, a share of the mean predictor's error that scales with the data")
    p.add_argument("--wrist-kind", choices=("wrist", "armvec"), default="wrist",
                   help="the wrist model the target models and baselines (Tables 2-4) stand on: the paper's MLP "
                        "(default) or armvec (arm vector + shoulder); the armvec row of Table 1 is there either way")
    p.add_argument("--torso", action="store_true",
                   help="simulate the campaign with the third band, on the sternum: the armvec model is trained "
                        "with and without it, and the targets on armvec stand on the one reading it (a --data "
                        "dataset with the band is read so without this flag)")
    p.add_argument("--workers", type=int, help="parallel training processes (default: up to 2 cores)")
    p.add_argument("--force", action="store_true", help="recompute runs already in the report's cache")
    p.set_defaults(run=_run_reproduce)


def _run_reproduce(args: argparse.Namespace) -> int:
    from imureach.study.reproduce import reproduce

    return reproduce(args.profile, args.out, args.data, args.seeds, args.workers, args.force, args.command_line,
                     args.wrist_threshold, args.wrist_kind, args.torso)


def _add_demo(commands) -> None:
    p = commands.add_parser("demo", help="run every stage end to end on simulated data")
    p.add_argument("--out", type=Path, default=Path("imureach-demo"), help="output folder (default imureach-demo)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--profile", default="quick",
                   help="training profile: quick (default) or tiny (a smoke run in well under a minute of training)")
    p.add_argument("--torso", action="store_true",
                   help="with the third band, on the sternum: simulated, read by the armvec model, sent by the "
                        "simulated device (framed protocol) and worn in the rendezvous study")
    from imureach.cli.view import add_rerun_option

    add_rerun_option(p)  # the streaming and rendezvous stages in 3-D
    p.set_defaults(run=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from imureach.demo import run_demo

    return run_demo(args.out, seed=args.seed, profile=args.profile, rerun=args.rerun, torso=args.torso)


def add_commands(commands) -> None:
    _add_reproduce(commands)
    _add_demo(commands)
