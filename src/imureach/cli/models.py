"""`imureach train`, `evaluate`, `baselines`: fitting and judging the models."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from imureach.errors import InputError


def _add_train(commands) -> None:
    train = commands.add_parser("train", help="train the wrist-position or the target model")
    models = train.add_subparsers(title="models", metavar="MODEL")
    wrist = models.add_parser("wrist", help="the wrist-position MLP (paper's map Gamma)")
    _train_common(wrist)
    wrist.add_argument("--hidden", default="512,512,512", help="hidden layer widths (default 512,512,512)")
    wrist.add_argument("--kind", default="wrist", choices=("wrist", "armvec"),
                       help="wrist: the paper's MLP (default); armvec: the arm vector (wrist - shoulder) "
                            "and the shoulder's place, each from its own MLP; `stream --shoulder` replaces the latter")
    wrist.add_argument("--body-inputs", action="store_true",
                       help="armvec: the participant's height and segment lengths as inputs (train on a population)")
    wrist.add_argument("--torso-inputs", action="store_true",
                       help="armvec: the torso band's tilt and heading as inputs, with a two-band path where it is "
                            "absent, and the trunk's lean from it (a dataset simulated or recorded with the torso "
                            "band)")
    wrist.add_argument("--mount-frame", action="store_true",
                       help="armvec: read the bands in the nominal mount's frames, the device's errors fitted on "
                            "the training data and each donning's mount from its poses at rest (all channels)")
    wrist.add_argument("--mount-augment", action="store_true",
                       help="train on samples turned as if the bands had been put on otherwise (12 deg about the "
                            "segment, 3 deg about each cross axis)")
    wrist.set_defaults(run=_run_train_wrist)
    target = models.add_parser("target", help="LSTM-Pos, or the plain LSTM with --input raw (paper's map Phi)")
    _train_common(target)
    target.add_argument("--wrist", type=Path, help="wrist model checkpoint (needed unless --input raw)")
    target.add_argument("--input", default="positions", choices=("positions", "raw+positions", "raw"))
    target.add_argument("--window", type=int, help="H, samples per window (default 60)")
    target.add_argument("--branches", type=int, help="a, parallel LSTM layers per row (default 4)")
    target.add_argument("--rows", type=int, help="b, rows of LSTM layers (default 2)")
    target.add_argument("--hidden-size", type=int, help="m, LSTM hidden size (default 24; recurrent: GRU, 64)")
    target.add_argument("--oof-folds", type=int, default=0, metavar="K",
                        help="train on out-of-fold wrist estimates from K wrist models retrained without each fold "
                             "of sessions; 0 (default): the wrist model's in-sample estimates, as the paper")
    target.add_argument("--kind", default="target", choices=("target", "recurrent", "posterior"),
                        help="target: LSTM-Pos on windows of H samples (default); recurrent: a GRU stepped once per "
                             "sample from the reach's start, a prediction from its first sample (no curriculum); "
                             "posterior: that GRU giving a distribution over the board's cells, calibrated on the "
                             "held-out sessions, its point the one of least expected distance")
    target.set_defaults(run=_run_train_target)


def _train_common(p) -> None:
    p.add_argument("--data", type=Path, required=True, help="dataset folder (its train split is used)")
    p.add_argument("--out", type=Path, required=True, help="checkpoint folder to write")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it holds a checkpoint of this kind")
    p.add_argument("--feature-set", default="all", help="all, accel, accel_mag, gyro, mag, wrist_only, upper_arm_only")
    p.add_argument("--epochs", type=int)
    p.add_argument("--batch-size", type=int)
    p.add_argument("--lr", type=float, help="learning rate")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-curriculum", action="store_true", help="direct training on every time step")
    p.add_argument("--curriculum-block", type=int, help="time steps admitted per curriculum stage")
    p.add_argument("--curriculum-threshold", type=float, help="training error (mm) that admits the next block")
    p.add_argument("--selection", choices=("after_curriculum", "every_epoch"),
                   help="the epoch kept: the best held-out one after the curriculum completes (default, the "
                        "paper's rule) or over every epoch")
    p.add_argument("--patience", type=int, metavar="N",
                   help="stop once N epochs after the curriculum completes bring no better validation error "
                        "than the one --selection keeps (default 0: every epoch)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run from its last epoch")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _train_config(args: argparse.Namespace, base):
    import dataclasses

    curriculum = base.curriculum
    changes = {k: v for k, v in {"block": args.curriculum_block, "threshold_mm": args.curriculum_threshold}.items()
               if v is not None}
    curriculum = dataclasses.replace(curriculum, enabled=not args.no_curriculum, **changes)
    top = {k: v for k, v in {"epochs": args.epochs, "batch_size": args.batch_size, "learning_rate": args.lr,
                             "selection": args.selection, "patience": args.patience}.items() if v is not None}
    return dataclasses.replace(base, seed=args.seed, curriculum=curriculum, **top)


def _fit_and_save(args: argparse.Namespace, train) -> int:
    from imureach.models.checkpoint import save_checkpoint
    from imureach.outputs import check_replace, checkpoint_kind

    # before hours of training: --out must be new, empty, or this kind of checkpoint with --overwrite
    check_replace(args.out, checkpoint_kind(args.kind), args.overwrite, command="train")
    state_dir = args.out.parent / f".{args.out.name}.training"
    if state_dir.exists() and not args.resume:
        raise InputError(f"{state_dir} holds an interrupted run; pass --resume to continue it or delete it")
    checkpoint = train(state_dir)
    save_checkpoint(checkpoint, args.out)
    shutil.rmtree(state_dir, ignore_errors=True)
    metrics = checkpoint.metrics
    print(f"wrote {args.out}: {checkpoint.parameter_count} parameters, curriculum {metrics['status']} "
          f"({metrics['fraction_reached']:.0%} of time steps admitted), "
          f"best validation error {metrics['val_mm']:.1f} mm")
    if metrics["status"] != "complete":
        print(f"imureach: warning: the curriculum is {metrics['status']}: the run "
              + ("never reached the threshold within a stage's epoch budget (disqualified)" if metrics["status"] ==
                 "disqualified" else "ran out of epochs before admitting every time step")
              + "; raise --epochs, --curriculum-block or --curriculum-threshold", file=sys.stderr)
        return 3
    return 0


def _run_train_wrist(args: argparse.Namespace) -> int:
    import dataclasses

    from imureach.data.dataset import read_dataset
    from imureach.models.armvec import ArmVecModelConfig
    from imureach.models.wrist import WristModelConfig
    from imureach.train.armvec import train_armvec
    from imureach.train.augment import MountAugmentConfig
    from imureach.train.wrist import WristTrainConfig, train_wrist

    dataset = read_dataset(args.data)
    hidden = tuple(int(h) for h in args.hidden.split(","))
    config_type, train = (ArmVecModelConfig, train_armvec) if args.kind == "armvec" else (WristModelConfig,
                                                                                          train_wrist)
    for flag, given in (("--body-inputs", args.body_inputs), ("--torso-inputs", args.torso_inputs),
                        ("--mount-frame", args.mount_frame)):
        if given and args.kind != "armvec":
            raise InputError(f"{flag} is for an armvec model: add --kind armvec")
    extra = {name: True for name, given in (("body_inputs", args.body_inputs), ("torso_inputs", args.torso_inputs),
                                            ("trunk_lean", args.torso_inputs),
                                            ("mount_frame", args.mount_frame)) if given}
    model_config = config_type(feature_set=args.feature_set, hidden_sizes=hidden, **extra)
    train_config = _train_config(args, WristTrainConfig())
    if args.mount_augment:
        train_config = dataclasses.replace(train_config, mount_augment=MountAugmentConfig(enabled=True))
    return _fit_and_save(args, lambda state: train(dataset, model_config, train_config, state,
                                                   not args.quiet))


def _run_train_target(args: argparse.Namespace) -> int:
    import dataclasses

    from imureach.data.dataset import read_dataset
    from imureach.models.checkpoint import load_checkpoint
    from imureach.models.target import TargetModelConfig
    from imureach.train.target import TargetTrainConfig, train_target

    if args.kind in ("recurrent", "posterior"):
        return _run_train_recurrent(args)
    dataset = read_dataset(args.data)
    sizes = {k: v for k, v in {"window": args.window, "branches": args.branches, "rows": args.rows,
                               "hidden_size": args.hidden_size}.items() if v is not None}
    model_config = TargetModelConfig(input=args.input, feature_set=args.feature_set, **sizes)
    wrist = load_checkpoint(args.wrist) if args.wrist else None
    train_config = dataclasses.replace(_train_config(args, TargetTrainConfig()), oof_folds=args.oof_folds)
    return _fit_and_save(args, lambda state: train_target(dataset, wrist, model_config, train_config, state,
                                                          not args.quiet))


def _run_train_recurrent(args: argparse.Namespace) -> int:
    import dataclasses

    from imureach.data.dataset import read_dataset
    from imureach.models.checkpoint import load_checkpoint
    from imureach.models.posterior import PosteriorModelConfig
    from imureach.models.recurrent import RecurrentModelConfig
    from imureach.train.recurrent import RecurrentTrainConfig, train_recurrent

    given = [flag for flag, value in (("--window", args.window), ("--branches", args.branches), ("--rows", args.rows),
                                      ("--curriculum-block", args.curriculum_block),
                                      ("--curriculum-threshold", args.curriculum_threshold)) if value is not None]
    if given:
        raise InputError(f"{', '.join(given)}: for LSTM-Pos (--kind target); the {args.kind} model reads no window "
                         "and trains without a curriculum: drop them")
    dataset = read_dataset(args.data)
    sizes = {"hidden_size": args.hidden_size} if args.hidden_size is not None else {}
    config_type = PosteriorModelConfig if args.kind == "posterior" else RecurrentModelConfig
    if args.kind == "posterior":
        sizes["cells"] = dataset.meta.board.n_cells
    model_config = config_type(input=args.input, feature_set=args.feature_set, **sizes)
    wrist = load_checkpoint(args.wrist) if args.wrist else None
    train_config = dataclasses.replace(_train_config(args, RecurrentTrainConfig()).without_curriculum(),
                                       oof_folds=args.oof_folds)
    return _fit_and_save(args, lambda state: train_recurrent(dataset, wrist, model_config, train_config, state,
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

    _check_results_folder(args.out, "evaluate")
    dataset = read_dataset(args.data)
    results = [evaluate_checkpoint(load_checkpoint(path), dataset, args.split) for path in args.model]
    _report(results, dataset, args.out)
    return 0


def _check_results_folder(out: Path, command: str) -> None:
    """results.json and figures go into --out: never into a dataset, a checkpoint or another report."""
    from imureach.outputs import EVALUATION, check_into

    check_into(out, EVALUATION, command=command)


def _report(results, dataset, out: Path) -> None:
    from imureach.eval.evaluate import results_table, write_results
    from imureach.viz.evaluation import (
        plot_error_over_time,
        plot_error_vs_window,
        plot_heatmaps,
    )
    from imureach.viz.motion import plot_error_over_motion

    print("\n".join(results_table(results)))
    files = [write_results(results, out / "results.json")]
    targets = [r for r in results if r.kind == "target"]
    if targets:
        files.append(plot_error_over_time(targets, dataset.meta.sample_rate_hz, out / "error_over_time.png"))
    if any(r.summary.phase_pct for r in results):  # datasets that label each reach's onset and end
        files.append(plot_error_over_motion(results, out / "error_over_motion.png"))
    if len({r.info.get("window") for r in targets}) > 1:
        files.append(plot_error_vs_window(targets, out / "error_vs_window.png"))
    for r in results:
        files.append(plot_heatmaps(r, dataset.meta.board, out / f"heatmap_{_slug(r.name)}.png"))
    print("wrote " + ", ".join(str(f) for f in files))


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in name).strip("_")


def _add_baselines(commands) -> None:
    p = commands.add_parser("baselines",
                            help="evaluate the baselines (mean_target, min_jerk, nearest_neighbour, filter_fk)")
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

    _check_results_folder(args.out, "baselines")
    dataset = read_dataset(args.data)
    models = [evaluate_checkpoint(load_checkpoint(path), dataset, args.split) for path in args.model]
    baselines = evaluate_baselines(dataset, load_checkpoint(args.wrist), args.split, args.window)
    _report(models + baselines, dataset, args.out)
    return 0


def add_commands(commands) -> None:
    _add_train(commands)
    _add_evaluate(commands)
    _add_baselines(commands)
