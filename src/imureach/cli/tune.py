"""`imureach tune`: hyper-parameter search on this machine, or with workers on many machines."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from imureach.errors import InputError

DEFAULT_OUT = Path("imureach-tune")
JOURNAL = "study.journal"


def add_commands(commands) -> None:
    tune = commands.add_parser("tune", help="hyper-parameter search (Optuna), locally or with workers on many machines",
                               description="Create (or resume) a study, run --workers local workers until it has "
                                           "--trials finished trials, export the best trial and write the report.")
    _study_options(tune)
    _worker_options(tune)
    tune.set_defaults(run=_run_tune)
    steps = tune.add_subparsers(title="tune commands", metavar="COMMAND")
    create = steps.add_parser("create", help="create the study and its queue of trials, for workers to join")
    _study_options(create)
    create.set_defaults(run=_run_create)
    worker = steps.add_parser("worker", help="join a study: run its waiting trials until none is left")
    _join_options(worker)
    _copy_options(worker)
    _worker_options(worker)
    worker.set_defaults(run=_run_worker)
    report = steps.add_parser("report", help="figures and a table of a study's best trials")
    report.add_argument("--study", help="study name (default: the storage's only study)")
    report.add_argument("--storage", default=str(DEFAULT_OUT / JOURNAL), help=f"the study's storage (default "
                        f"{DEFAULT_OUT / JOURNAL})")
    report.add_argument("--out", type=Path, default=DEFAULT_OUT / "report",
                        help=f"folder for the figures (default {DEFAULT_OUT / 'report'})")
    report.set_defaults(run=_run_report)
    export = steps.add_parser("export", help="the best trial as a checkpoint folder (best/) and best.json")
    _join_options(export)
    _copy_options(export)
    export.set_defaults(run=_run_export)


def _study_options(p) -> None:
    p.add_argument("--model", help="wrist or target")
    p.add_argument("--trials", type=int, default=20, help="trials that finish, over all workers (default 20)")
    p.add_argument("--data", type=Path,
                   help="dataset folder (default: simulate the quick profile's campaign into --out)")
    p.add_argument("--wrist", type=Path, help="target model: the wrist checkpoint (default: train one into --out)")
    p.add_argument("--study", help="study name (default: the model's name)")
    p.add_argument("--storage", help=f"journal file, sqlite:///FILE or postgresql://... (default OUT/{JOURNAL})")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--seed", type=int, default=0, help="training seed of every trial; root of the sampler seeds")
    p.add_argument("--feature-set", default="all", help="input features of every trial (default all)")
    p.add_argument("--epochs", type=int, help="epochs per trial (default: the quick profile's)")


def _worker_options(p) -> None:
    p.add_argument("--workers", type=int, default=1, help="worker processes on this machine (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def _copy_options(p) -> None:
    p.add_argument("--data", type=Path, help="this machine's copy of the study's dataset (default: its path)")
    p.add_argument("--wrist", type=Path, help="this machine's copy of the study's wrist model (target studies)")


def _join_options(p) -> None:
    p.add_argument("--study", help="study name (default: the storage's only study)")
    p.add_argument("--storage", help=f"the study's storage (default OUT/{JOURNAL})")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")


def _url(args: argparse.Namespace) -> str:
    return args.storage or str(args.out / JOURNAL)


def _check_out(out: Path, command: str) -> None:
    """The study's files go into --out: never into a dataset, a checkpoint or another command's folder."""
    from imureach.outputs import TUNING, check_into

    check_into(out, TUNING, command=command)


def _check(args: argparse.Namespace):
    """The tunable model of --model, once the options are checked (before any file is made)."""
    from imureach.tune.models import tunable
    from imureach.tune.spec import check_trials

    if args.model is None:
        raise InputError("tune: --model is required (wrist or target)")
    model = tunable(args.model)
    check_trials(args.trials)
    return model


def _spec(args: argparse.Namespace, model):
    from imureach.config import to_dict
    from imureach.data.dataset import read_dataset
    from imureach.models.checkpoint import load_checkpoint
    from imureach.tune.campaign import default_dataset, default_wrist
    from imureach.tune.spec import TuneSpec

    data = args.data or default_dataset(args.out, args.seed)
    dataset = read_dataset(data)
    wrist, wrist_hash = "", ""
    if model.name == "target":
        path = args.wrist or default_wrist(dataset, args.out, args.seed, progress=not getattr(args, "quiet", False))
        wrist, wrist_hash = str(Path(path).resolve()), load_checkpoint(path).weights_hash
    changes = {"seed": args.seed} | ({"epochs": args.epochs} if args.epochs is not None else {})
    train = dataclasses.replace(model.trial_train, **changes)
    return TuneSpec(model=model.name, data=str(Path(data).resolve()), data_hash=dataset.meta.content_hash,
                    trials=args.trials, seed=args.seed, feature_set=args.feature_set, wrist=wrist,
                    wrist_hash=wrist_hash, train=to_dict(train))


def _quiet_optuna() -> None:
    import logging

    import optuna

    optuna.logging.set_verbosity(logging.WARNING)  # the progress bar and the summary say what matters


def _run_tune(args: argparse.Namespace) -> int:
    from imureach.tune.run import tune
    from imureach.tune.storage import open_storage

    _quiet_optuna()
    model = _check(args)
    _check_out(args.out, "tune")
    open_storage(_url(args))  # a bad URL fails before any data is made
    spec = _spec(args, model)
    name = args.study or spec.model
    exported = tune(spec, name, _url(args), args.workers, args.out, progress=not args.quiet)
    _print_export(exported)
    return _report(name, _url(args), args.out / "report")


def _run_create(args: argparse.Namespace) -> int:
    from imureach.tune.queue import create_or_resume
    from imureach.tune.storage import open_storage, redact

    _quiet_optuna()
    model = _check(args)
    _check_out(args.out, "tune create")
    storage = open_storage(_url(args))  # a bad URL fails before any data is made
    spec = _spec(args, model)
    name, url = args.study or spec.model, _url(args)
    _, created = create_or_resume(storage, name, spec)
    print(f"{'created' if created else 'resumed'} study {name!r} ({spec.trials} trials) in {redact(url)}; on each "
          f"machine run: imureach tune worker --study {name} --storage {redact(url)} --data DIR")
    return 0


def _study_name(args: argparse.Namespace, storage) -> str:
    from imureach.tune.storage import study_names

    if args.study:
        return args.study
    names = study_names(storage)
    if len(names) != 1:
        raise InputError(f"the storage holds {len(names)} studies ({', '.join(names) or 'none'}); "
                         "name one with --study")
    return names[0]


def _run_worker(args: argparse.Namespace) -> int:
    from imureach.tune.queue import count, load
    from imureach.tune.run import run_local_workers
    from imureach.tune.spec import spec_of
    from imureach.tune.storage import open_storage
    from imureach.tune.worker import load_setup

    _quiet_optuna()
    _check_out(args.out, "tune worker")
    url = _url(args)
    storage = open_storage(url, create=False)
    name = _study_name(args, storage)
    spec = spec_of(load(storage, name))
    load_setup(spec, args.out, args.data, args.wrist)  # a missing or different dataset fails here, once
    run_local_workers(url, name, args.out, args.workers, spec.trials, not args.quiet, args.data, args.wrist)
    counts = {state.name.lower(): n for state, n in count(storage, name).items()}
    print(f"study {name!r}: " + ", ".join(f"{n} {state}" for state, n in counts.items()))
    return 0


def _run_report(args: argparse.Namespace) -> int:
    from imureach.outputs import TUNING_REPORT, check_into
    from imureach.tune.storage import open_storage

    check_into(args.out, TUNING_REPORT, command="tune report")
    return _report(_study_name(args, open_storage(args.storage, create=False)), args.storage, args.out)


def _report(name: str, url: str, out: Path) -> int:
    from imureach.tune.queue import load
    from imureach.tune.report import best_trials, summary, table, write_report
    from imureach.tune.storage import open_storage

    study = load(open_storage(url), name)
    counts = summary(study)
    print(f"study {name!r}: " + ", ".join(f"{n} {state}" for state, n in counts.items() if n))
    print("\n".join(table(best_trials(study))))
    files = write_report(study, out)
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def _run_export(args: argparse.Namespace) -> int:
    from imureach.tune.export import export_best
    from imureach.tune.queue import load
    from imureach.tune.spec import spec_of
    from imureach.tune.storage import open_storage
    from imureach.tune.worker import load_setup

    _check_out(args.out, "tune export")
    storage = open_storage(_url(args), create=False)
    study = load(storage, _study_name(args, storage))
    _print_export(export_best(study, load_setup(spec_of(study), args.out, args.data, args.wrist), args.out))
    return 0


def _print_export(exported) -> None:
    metrics = exported.trial.user_attrs
    print(f"best: trial {exported.trial.number}, validation error {metrics['val_mm']:.1f} mm "
          f"({exported.source}) -> {exported.checkpoint}, configuration {exported.config}")
