"""`imureach simulate` and `imureach data`: making and inspecting datasets."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from imureach.cli import record
from imureach.config import from_dict, to_dict
from imureach.errors import InputError


def _add_simulate(commands) -> None:
    p = commands.add_parser("simulate", help="simulate a labelled reaching dataset")
    p.add_argument("--out", type=Path, help="dataset folder to write")
    p.add_argument("--config", type=Path, help="simulator config JSON (see --print-config); options below override it")
    p.add_argument("--campaign", help="start from a named campaign, e.g. quick or population (see docs/simulator.md); "
                   "options below override it")
    p.add_argument("--seed", type=int)
    p.add_argument("--train-per-cell", type=int, help="training reaches per board cell (default 20)")
    p.add_argument("--test-per-cell", type=int, help="test reaches per board cell (default 8)")
    p.add_argument("--train-sessions", type=int, help="donning sessions in the training split (default 6)")
    p.add_argument("--test-sessions", type=int, help="donning sessions in the test split (default 3)")
    p.add_argument("--participants", help="comma-separated paper participants in both splits: p1,p2,p3 (default p1)")
    p.add_argument("--heldout", help="comma-separated paper participants in the test split only, e.g. p2,p3")
    p.add_argument("--arm", choices=("left", "right"), help="arm wearing the device (default left)")
    p.add_argument("--cell-size", type=float, help="board cell size in metres (default 0.10)")
    p.add_argument("--ideal-sensors", action="store_true", help="noise-free, error-free IMU signals")
    p.add_argument("--torso", action="store_true", help="wear a third band, on the sternum (schema version 2; "
                   "the arm's bands record the same reaches as without it)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset folder")
    p.add_argument("--print-config", action="store_true", help="print the resolved config as JSON and exit")
    p.set_defaults(run=_run_simulate)


def simulator_config_from_args(args: argparse.Namespace):
    import dataclasses

    from imureach.sim.config import PAPER_PARTICIPANTS, SimulatorConfig
    from imureach.textfile import read_json

    config = SimulatorConfig()
    if args.config and args.campaign:
        raise InputError("simulate: give --config FILE or --campaign NAME, not both")
    if args.campaign:
        from imureach.sim.campaigns import campaign

        config = campaign(args.campaign, seed=0 if args.seed is None else args.seed)
    if args.config:
        text = read_json(args.config, "write one with `imureach simulate --print-config > FILE`")
        config = from_dict(SimulatorConfig, text, where=str(args.config))

    def people(names: str):
        unknown = [n for n in names.split(",") if n not in PAPER_PARTICIPANTS]
        if unknown:
            raise InputError(f"unknown participant(s) {unknown}; choose from {sorted(PAPER_PARTICIPANTS)} "
                             "or describe others in a --config file")
        return tuple(PAPER_PARTICIPANTS[n] for n in names.split(","))

    protocol = {
        key: value
        for key, value in {
            "train_per_cell": args.train_per_cell,
            "test_per_cell": args.test_per_cell,
            "train_sessions": args.train_sessions,
            "test_sessions": args.test_sessions,
        }.items()
        if value is not None
    }
    changes: dict = {}
    if protocol:
        changes["protocol"] = dataclasses.replace(config.protocol, **protocol)
    if args.seed is not None:
        changes["seed"] = args.seed
    if args.participants:
        changes["participants"] = people(args.participants)
    if args.heldout:
        changes["heldout_participants"] = people(args.heldout)
    if args.cell_size is not None:
        changes["board"] = dataclasses.replace(config.board, cell_size_m=args.cell_size)
    if args.ideal_sensors:
        changes["imu"] = dataclasses.replace(config.imu, enabled=False)
    if args.torso:
        changes["torso"] = dataclasses.replace(config.torso, enabled=True)
    config = dataclasses.replace(config, **changes)
    if args.arm:
        config = dataclasses.replace(
            config,
            participants=tuple(dataclasses.replace(p, arm=args.arm) for p in config.participants),
            heldout_participants=tuple(dataclasses.replace(p, arm=args.arm) for p in config.heldout_participants),
        )
    return config


def _run_simulate(args: argparse.Namespace) -> int:
    from imureach.data.dataset import write_dataset
    from imureach.data.summary import summarize
    from imureach.sim.simulator import simulate_dataset

    config = simulator_config_from_args(args)
    if args.print_config:
        print(json.dumps(to_dict(config), indent=2))
        return 0
    if args.out is None:
        raise InputError("simulate: --out DIR is required (the dataset folder to write)")
    start = time.perf_counter()
    dataset = simulate_dataset(config)
    write_dataset(dataset, args.out, overwrite=args.overwrite)
    print(f"wrote {args.out} in {time.perf_counter() - start:.1f} s")
    from imureach.data.dataset import read_dataset

    print("\n".join(summarize(read_dataset(args.out), str(args.out))))
    return 0


def _add_data(commands) -> None:
    parser = commands.add_parser("data", help="inspect or export a dataset")
    data = parser.add_subparsers(title="data commands", metavar="COMMAND")
    info = data.add_parser("info", help="print a summary of a dataset")
    info.add_argument("path", type=Path)
    info.set_defaults(run=_run_info)
    plot = data.add_parser("plot", help="write a PNG of one episode or of the target coverage")
    plot.add_argument("path", type=Path)
    what = plot.add_mutually_exclusive_group(required=True)
    what.add_argument("--episode", type=int, help="episode_index to draw")
    what.add_argument("--coverage", action="store_true", help="targets over the board")
    plot.add_argument("--out", type=Path, help="PNG file (default: next to the dataset)")
    plot.set_defaults(run=_run_plot)
    mcap = data.add_parser("mcap", help="a dataset or a recording as an MCAP file of ROS 2 messages (docs/ros.md)")
    mcap.add_argument("path", type=Path, help="dataset or recording folder")
    mcap.add_argument("--out", type=Path, required=True, help="FILE.mcap to write (an existing MCAP file is replaced)")
    mcap.add_argument("--episode", type=int, help="only this episode: a dataset's episode_index, a recording's "
                      "prompt number (default: all, in order)")
    mcap.set_defaults(run=_run_mcap)


def _run_info(args: argparse.Namespace) -> int:
    from imureach.data.dataset import read_dataset
    from imureach.data.summary import summarize

    print("\n".join(summarize(read_dataset(args.path), str(args.path))))
    return 0


def _run_plot(args: argparse.Namespace) -> int:
    from imureach.data.dataset import read_dataset
    from imureach.viz.dataset import plot_coverage, plot_episode

    dataset = read_dataset(args.path)
    if args.coverage:
        out = plot_coverage(dataset, args.out or args.path / "coverage.png")
    else:
        out = plot_episode(dataset, args.episode, args.out or args.path / f"episode_{args.episode}.png")
    print(f"wrote {out}")
    return 0


def _run_mcap(args: argparse.Namespace) -> int:
    from imureach.ros.export import export_folder

    done = export_folder(args.path, args.out, args.episode)
    topics = ", ".join(f"{topic} {count}" for topic, count in done.counts.items())
    episodes = f"{done.episodes} episode" + ("s" if done.episodes != 1 else "")
    print(f"wrote {done.path}: {done.kind} {args.path}, {episodes}, {done.samples} samples ({topics})")
    return 0


def _add_import(commands) -> None:
    imports = commands.add_parser("import", help="bring existing recordings into the dataset format").add_subparsers(
        title="formats", metavar="FORMAT")
    p = imports.add_parser("legacy", help="the original lab's TRAIN/ and TEST/ folders of per-episode pickles")
    p.add_argument("folder", type=Path)
    p.add_argument("--out", type=Path, required=True, help="dataset folder to write")
    p.add_argument("--units", default="deg/s,g,mG",
                   help="units of imu_data's gyro, accel, mag rows (default deg/s,g,mG)")
    p.add_argument("--participant", default="p1", help="participant name (default p1)")
    p.add_argument("--upper-arm", type=float, default=0.29, help="upper-arm length, m (default 0.29)")
    p.add_argument("--forearm", type=float, default=0.285, help="forearm length, m (default 0.285)")
    p.add_argument("--arm", default="left", choices=("left", "right"))
    p.add_argument("--train-sessions", type=int, default=2,
                   help="cut the TRAIN files, in name order, into this many sessions (default 2)")
    p.add_argument("--board-fit", default="cells", choices=("cells", "none"),
                   help="fit the board frame from the cells' final wrist positions (default), or only subtract "
                        "the board's position")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(run=_run_import_legacy)
    record.add_import_mocap(imports)


def _run_import_legacy(args: argparse.Namespace) -> int:
    from imureach.data.dataset import read_dataset, write_dataset
    from imureach.data.legacy import LegacyImportConfig, import_legacy
    from imureach.data.legacy_units import LegacyUnits
    from imureach.data.meta import Participant
    from imureach.data.summary import summarize

    gyro, accel, mag = (args.units.split(",") + ["", "", ""])[:3]
    config = LegacyImportConfig(units=LegacyUnits(gyro=gyro, accel=accel, mag=mag),
                                participant=Participant(args.participant, args.upper_arm, args.forearm, arm=args.arm),
                                train_sessions=args.train_sessions, board_fit=args.board_fit)
    dataset = import_legacy(args.folder, config)
    write_dataset(dataset, args.out, overwrite=args.overwrite)
    fit = dataset.meta.source["board_fit"]
    if fit["rms_m"] is not None:
        print(f"board frame fitted from the cells' final wrist positions: RMS residual {1000 * fit['rms_m']:.1f} mm")
    print("\n".join(summarize(read_dataset(args.out), str(args.out))))
    return 0


def add_commands(commands) -> None:
    _add_simulate(commands)
    _add_data(commands)
    _add_import(commands)
