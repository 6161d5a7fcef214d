"""The ``imureach`` command: thin argument parsing over library functions."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from imureach.config import ConfigError, from_dict, to_dict
from imureach.data.errors import DatasetError


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.command_line = "imureach " + " ".join(sys.argv[1:] if argv is None else argv)  # for reports
    if not hasattr(args, "run"):
        parser.print_help()
        return 2
    try:
        return args.run(args) or 0
    except (DatasetError, ConfigError, ValueError, FileNotFoundError) as error:  # CheckpointError too
        print(f"imureach: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("imureach: interrupted", file=sys.stderr)
        return 130


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="imureach", description=__doc__)
    commands = parser.add_subparsers(title="commands", metavar="COMMAND")
    _add_simulate(commands)
    _add_data(commands)
    _add_train(commands)
    _add_evaluate(commands)
    _add_baselines(commands)
    _add_reproduce(commands)
    _add_demo(commands)
    return parser


def _add_simulate(commands) -> None:
    p = commands.add_parser("simulate", help="simulate a labelled reaching dataset")
    p.add_argument("--out", type=Path, help="dataset folder to write")
    p.add_argument("--config", type=Path, help="simulator config JSON (see --print-config); options below override it")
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
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset folder")
    p.add_argument("--print-config", action="store_true", help="print the resolved config as JSON and exit")
    p.set_defaults(run=_run_simulate)


def simulator_config_from_args(args: argparse.Namespace):
    import dataclasses

    from imureach.sim.config import PAPER_PARTICIPANTS, SimulatorConfig

    config = SimulatorConfig()
    if args.config:
        config = from_dict(SimulatorConfig, json.loads(Path(args.config).read_text()), where=str(args.config))

    def people(names: str):
        unknown = [n for n in names.split(",") if n not in PAPER_PARTICIPANTS]
        if unknown:
            raise ValueError(f"unknown participant(s) {unknown}; choose from {sorted(PAPER_PARTICIPANTS)} "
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
        raise ValueError("simulate: --out DIR is required (the dataset folder to write)")
    start = time.perf_counter()
    dataset = simulate_dataset(config)
    write_dataset(dataset, args.out, overwrite=args.overwrite)
    print(f"wrote {args.out} in {time.perf_counter() - start:.1f} s")
    from imureach.data.dataset import read_dataset

    print("\n".join(summarize(read_dataset(args.out), str(args.out))))
    return 0


def _add_data(commands) -> None:
    data = commands.add_parser("data", help="inspect a dataset").add_subparsers(title="data commands", metavar="COMMAND")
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


def _run_info(args: argparse.Namespace) -> int:
    from imureach.data.dataset import read_dataset
    from imureach.data.summary import summarize

    print("\n".join(summarize(read_dataset(args.path), str(args.path))))
    return 0


def _run_plot(args: argparse.Namespace) -> int:
    from imureach.data.dataset import read_dataset
    from imureach.viz.dataset_plots import plot_coverage, plot_episode

    dataset = read_dataset(args.path)
    if args.coverage:
        out = plot_coverage(dataset, args.out or args.path / "coverage.png")
    else:
        out = plot_episode(dataset, args.episode, args.out or args.path / f"episode_{args.episode}.png")
    print(f"wrote {out}")
    return 0


def _add_train(commands) -> None:
    train = commands.add_parser("train", help="train the wrist-position or the target model")
    models = train.add_subparsers(title="models", metavar="MODEL")
    wrist = models.add_parser("wrist", help="the wrist-position MLP (paper's map Gamma)")
    _train_common(wrist)
    wrist.add_argument("--hidden", default="512,512,512", help="hidden layer widths (default 512,512,512)")
    wrist.set_defaults(run=_run_train_wrist)
    target = models.add_parser("target", help="LSTM-Pos, or the plain LSTM with --input raw (paper's map Phi)")
    _train_common(target)
    target.add_argument("--wrist", type=Path, help="wrist model checkpoint (needed unless --input raw)")
    target.add_argument("--input", default="positions", choices=("positions", "raw+positions", "raw"))
    target.add_argument("--window", type=int, help="H, samples per window (default 60)")
    target.add_argument("--branches", type=int, help="a, parallel LSTM layers per row (default 4)")
    target.add_argument("--rows", type=int, help="b, rows of LSTM layers (default 2)")
    target.add_argument("--hidden-size", type=int, help="m, LSTM hidden size (default 24)")
    target.set_defaults(run=_run_train_target)


def _train_common(p) -> None:
    p.add_argument("--data", type=Path, required=True, help="dataset folder (its train split is used)")
    p.add_argument("--out", type=Path, required=True, help="checkpoint folder to write")
    p.add_argument("--feature-set", default="all", help="all, accel, accel_mag, gyro, mag, wrist_only, upper_arm_only")
    p.add_argument("--epochs", type=int)
    p.add_argument("--batch-size", type=int)
    p.add_argument("--lr", type=float, help="learning rate")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-curriculum", action="store_true", help="direct training on every time step")
    p.add_argument("--curriculum-block", type=int, help="time steps admitted per curriculum stage")
    p.add_argument("--curriculum-threshold", type=float, help="training error (mm) that admits the next block")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its last epoch")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _train_config(args: argparse.Namespace, base):
    import dataclasses

    curriculum = base.curriculum
    changes = {k: v for k, v in {"block": args.curriculum_block, "threshold_mm": args.curriculum_threshold}.items()
               if v is not None}
    curriculum = dataclasses.replace(curriculum, enabled=not args.no_curriculum, **changes)
    top = {k: v for k, v in {"epochs": args.epochs, "batch_size": args.batch_size, "learning_rate": args.lr}.items()
           if v is not None}
    return dataclasses.replace(base, seed=args.seed, curriculum=curriculum, **top)


def _fit_and_save(args: argparse.Namespace, train) -> int:
    from imureach.models.checkpoint import save_checkpoint

    state_dir = args.out.parent / f".{args.out.name}.training"
    if state_dir.exists() and not args.resume:
        raise ValueError(f"{state_dir} holds an interrupted run; pass --resume to continue it or delete it")
    checkpoint = train(state_dir)
    save_checkpoint(checkpoint, args.out)
    shutil.rmtree(state_dir, ignore_errors=True)
    metrics = checkpoint.metrics
    print(f"wrote {args.out}: {checkpoint.parameter_count} parameters, curriculum {metrics['status']} "
          f"({metrics['fraction_reached']:.0%} of time steps admitted), best validation error {metrics['val_mm']:.1f} mm")
    if metrics["status"] != "complete":
        print(f"imureach: warning: the curriculum is {metrics['status']}: the run "
              + ("never reached the threshold within a stage's epoch budget (disqualified)" if metrics["status"] ==
                 "disqualified" else "ran out of epochs before admitting every time step")
              + "; raise --epochs, --curriculum-block or --curriculum-threshold", file=sys.stderr)
        return 3
    return 0


def _run_train_wrist(args: argparse.Namespace) -> int:
    from imureach.data.dataset import read_dataset
    from imureach.models.wrist import WristModelConfig
    from imureach.train.wrist import WristTrainConfig, train_wrist

    dataset = read_dataset(args.data)
    hidden = tuple(int(h) for h in args.hidden.split(","))
    model_config = WristModelConfig(feature_set=args.feature_set, hidden_sizes=hidden)
    train_config = _train_config(args, WristTrainConfig())
    return _fit_and_save(args, lambda state: train_wrist(dataset, model_config, train_config, state, not args.quiet))


def _run_train_target(args: argparse.Namespace) -> int:
    from imureach.data.dataset import read_dataset
    from imureach.models.checkpoint import load_checkpoint
    from imureach.models.target import TargetModelConfig
    from imureach.train.target import TargetTrainConfig, train_target

    dataset = read_dataset(args.data)
    sizes = {k: v for k, v in {"window": args.window, "branches": args.branches, "rows": args.rows,
                               "hidden_size": args.hidden_size}.items() if v is not None}
    model_config = TargetModelConfig(input=args.input, feature_set=args.feature_set, **sizes)
    wrist = load_checkpoint(args.wrist) if args.wrist else None
    train_config = _train_config(args, TargetTrainConfig())
    return _fit_and_save(args, lambda state: train_target(dataset, wrist, model_config, train_config, state,
                                                          not args.quiet))


def _add_evaluate(commands) -> None:
    p = commands.add_parser("evaluate", help="errors of trained models on a dataset split, with figures")
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--model", type=Path, nargs="+", required=True, help="checkpoint folder(s)")
    p.add_argument("--split", default="test")
    p.add_argument("--out", type=Path, required=True, help="folder for results.json and figures")
    p.set_defaults(run=_run_evaluate)


def _run_evaluate(args: argparse.Namespace) -> int:
    from imureach.data.dataset import read_dataset
    from imureach.eval.evaluate import evaluate_checkpoint
    from imureach.models.checkpoint import load_checkpoint

    dataset = read_dataset(args.data)
    results = [evaluate_checkpoint(load_checkpoint(path), dataset, args.split) for path in args.model]
    _report(results, dataset, args.out)
    return 0


def _report(results, dataset, out: Path) -> None:
    from imureach.eval.evaluate import results_table, write_results
    from imureach.eval.figures import (
        plot_error_over_time,
        plot_error_vs_window,
        plot_heatmaps,
    )

    print("\n".join(results_table(results)))
    files = [write_results(results, out / "results.json")]
    targets = [r for r in results if r.kind == "target"]
    if targets:
        files.append(plot_error_over_time(targets, dataset.meta.sample_rate_hz, out / "error_over_time.png"))
    if len({r.info.get("window") for r in targets}) > 1:
        files.append(plot_error_vs_window(targets, out / "error_vs_window.png"))
    for r in results:
        files.append(plot_heatmaps(r, dataset.meta.board, out / f"heatmap_{_slug(r.name)}.png"))
    print("wrote " + ", ".join(str(f) for f in files))


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_")


def _add_baselines(commands) -> None:
    p = commands.add_parser("baselines", help="evaluate the baselines (mean_target, min_jerk, nearest_neighbour, filter_fk)")
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--wrist", type=Path, required=True, help="wrist model whose estimates the target baselines use")
    p.add_argument("--model", type=Path, nargs="*", default=[], help="trained checkpoints to show alongside")
    p.add_argument("--window", type=int, default=60, help="predict from this frame on, as a model with this H")
    p.add_argument("--split", default="test")
    p.add_argument("--out", type=Path, required=True)
    p.set_defaults(run=_run_baselines)


def _run_baselines(args: argparse.Namespace) -> int:
    from imureach.data.dataset import read_dataset
    from imureach.eval.evaluate import evaluate_baselines, evaluate_checkpoint
    from imureach.models.checkpoint import load_checkpoint

    dataset = read_dataset(args.data)
    models = [evaluate_checkpoint(load_checkpoint(path), dataset, args.split) for path in args.model]
    baselines = evaluate_baselines(dataset, load_checkpoint(args.wrist), args.split, args.window)
    _report(models + baselines, dataset, args.out)
    return 0


def _add_reproduce(commands) -> None:
    p = commands.add_parser("reproduce", help="the paper's whole study, as a report (tables, figures, paper values)")
    p.add_argument("--profile", default="quick", help="quick (minutes) or full (the paper's protocol)")
    p.add_argument("--out", type=Path, default=Path("report"), help="report folder (default report)")
    p.add_argument("--data", type=Path, help="dataset folder (default: simulate the profile's dataset)")
    p.add_argument("--seeds", type=int, default=1, help="repeat every run with this many seeds")
    p.add_argument("--workers", type=int, help="parallel training processes (default: up to 2 cores)")
    p.add_argument("--force", action="store_true", help="recompute runs already in the report's cache")
    p.set_defaults(run=_run_reproduce)


def _run_reproduce(args: argparse.Namespace) -> int:
    from imureach.study.reproduce import reproduce

    return reproduce(args.profile, args.out, args.data, args.seeds, args.workers, args.force, args.command_line)


def _add_demo(commands) -> None:
    p = commands.add_parser("demo", help="run every stage end to end on simulated data")
    p.add_argument("--out", type=Path, default=Path("imureach-demo"), help="output folder (default imureach-demo)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(run=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from imureach.demo import run_demo

    return run_demo(args.out, seed=args.seed)


if __name__ == "__main__":
    sys.exit(main())
