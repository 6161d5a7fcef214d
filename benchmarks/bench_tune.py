"""Hyper-parameter search: the wall time of `imureach tune --model wrist --trials 20` from
nothing (the default campaign simulated into the output folder) with one and two workers, and
the tuned wrist MLP against the default configuration, both trained the same way (the trials'
training) with several seeds, on the validation session and on the test split.

    python benchmarks/bench_tune.py [--trials 20] [--seeds 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import statistics
import tempfile
import time
from pathlib import Path

import optuna
import torch
from optuna.trial import TrialState

from _report import write_section

from imureach.cli import main as imureach
from imureach.data.dataset import read_dataset
from imureach.eval.evaluate import evaluate_checkpoint
from imureach.tune.export import best_trial
from imureach.tune.spec import spec_of
from imureach.tune.storage import open_storage


def run_study(out: Path, trials: int, workers: int) -> tuple[optuna.Study, float, float]:
    """The study, its wall time (s) and the machine's 1-minute load average when it started."""
    load = os.getloadavg()[0]
    start = time.perf_counter()
    code = imureach(["tune", "--model", "wrist", "--trials", str(trials), "--workers", str(workers), "--out", str(out),
                     "--quiet"])
    seconds = time.perf_counter() - start
    if code != 0:
        raise SystemExit(f"imureach tune exited with {code}")
    return optuna.load_study(study_name="wrist", storage=open_storage(str(out / "study.journal"))), seconds, load


def train_both(study: optuna.Study, dataset, seeds: int) -> dict[str, list[tuple]]:
    """(validation mm, test mm, parameters, last epoch's training mm) per seed, for the default and
    the tuned configuration."""
    spec = spec_of(study)
    tunable = spec.tunable
    results: dict[str, list[tuple]] = {"default": [], "tuned": []}
    for seed in range(seeds):
        for label, params in (("default", tunable.default), ("tuned", best_trial(study).params)):
            train = dataclasses.replace(spec.train_config(), seed=seed)
            model_config, train_config = tunable.configs(params, spec.feature_set, train)
            checkpoint = tunable.train(dataset, None, model_config, train_config, None)
            test = evaluate_checkpoint(checkpoint, dataset).summary.mean_mm
            results[label].append((checkpoint.metrics["val_mm"], test, checkpoint.parameter_count,
                                   checkpoint.history[-1]["train_mm"]))
    return results


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seeds", type=int, default=3, help="training seeds of the default/tuned comparison")
    args = parser.parse_args()
    optuna.logging.set_verbosity(logging.WARNING)
    torch.set_num_threads(1)  # as in the trials' workers
    with tempfile.TemporaryDirectory() as tmp:
        study, *one = run_study(Path(tmp) / "one", args.trials, workers=1)
        study_two, *two = run_study(Path(tmp) / "two", args.trials, workers=2)
        dataset = read_dataset(Path(tmp) / "one" / "dataset")
        results = train_both(study, dataset, args.seeds)
        write(args, study, study_two, one, two, results)  # the journals live in the temporary folder


def _mean(rows, index) -> float:
    return statistics.fmean(row[index] for row in rows)


def write(args, study, study_two, one: list[float], two: list[float], results) -> None:
    def states(s):
        trials = s.get_trials(deepcopy=False)
        return ", ".join(f"{sum(t.state is st for t in trials)} {st.name.lower()}" for st in
                         (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL))

    best = best_trial(study)
    default = next(t for t in study.get_trials(deepcopy=False) if t.user_attrs.get("default"))
    params = ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in best.params.items())
    body = [
        f"`imureach tune --model wrist --trials {args.trials}` from nothing: the quick profile's campaign "
        "(252 train episodes in 3 sessions, the last one held out for validation; 84 test episodes) is "
        "simulated into the output folder, then every trial trains for the quick profile's 8 epochs.",
        "",
        "| workers | wall time (s), simulation and export included | load average at its start | trials | "
        "best validation error (mm) |",
        "|---:|---:|---:|---|---:|",
        f"| 1 | {one[0]:.0f} | {one[1]:.1f} | {states(study)} | {best.user_attrs['val_mm']:.1f} |",
        f"| 2 | {two[0]:.0f} | {two[1]:.1f} | {states(study_two)} | {best_trial(study_two).user_attrs['val_mm']:.1f} |",
        "",
        "The load average counts every process on the machine: where other work holds the cores, a "
        "second worker has no core of its own and the two-worker study is no faster.",
        "",
        f"In the one-worker study the default configuration (trial {default.number}) reached "
        f"{default.user_attrs['val_mm']:.1f} mm; the best, trial {best.number}: {params}.",
        "",
        f"Default against tuned, each trained the same way with seeds 0-{args.seeds - 1} (the study used seed 0), "
        "mean over the seeds; validation is the held-out session the study selected on, test the test split "
        "(never seen by the study):",
        "",
        "| configuration | parameters | validation error (mm) | test error (mm) |",
        "|---|---:|---:|---:|",
    ]
    for label in ("default", "tuned"):
        rows = results[label]
        body.append(f"| {label} | {rows[0][2]} | {_mean(rows, 0):.1f} | {_mean(rows, 1):.1f} |")
    val_ratio = _mean(results["tuned"], 0) / _mean(results["default"], 0)
    test_ratio = _mean(results["tuned"], 1) / _mean(results["default"], 1)
    per_seed = ", ".join(f"{t[0]:.1f} vs {d[0]:.1f}" for t, d in zip(results["tuned"], results["default"]))
    complete = sorted(t.user_attrs["val_mm"] for t in study.get_trials(deepcopy=False)
                      if t.state is TrialState.COMPLETE and t.user_attrs["status"] == "complete")
    body += ["", f"Tuned / default: validation {val_ratio:.3f}, test {test_ratio:.3f} "
                 f"(validation per seed, tuned vs default: {per_seed} mm). The gain is small because the "
                 "landscape is flat on this campaign: the validation errors of the one-worker study's "
                 f"{len(complete)} trials that completed the curriculum span "
                 f"{complete[0]:.1f} to {complete[-1]:.1f} mm "
                 f"(median {statistics.median(complete):.1f}), while the default's training error ends at "
                 f"{_mean(results['default'], 3):.1f} mm: the gap is that of a session the models never trained on."]
    print("\n".join(body))
    write_section("tune", f"python benchmarks/bench_tune.py --trials {args.trials} --seeds {args.seeds}",
                  "\n".join(body))


if __name__ == "__main__":
    main()
