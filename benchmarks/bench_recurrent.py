"""The recurrent and cell-posterior target models beside LSTM-Pos and the min-jerk and
nearest-neighbour baselines.

One simulated campaign (SimulatorConfig(), 840 / 336 reaches); per seed a quick wrist model (the
paper's MLP, WristTrainConfig(epochs=8)), LSTM-Pos on it (TargetTrainConfig()), the recurrent model
and the cell-posterior model on raw channels and positions (RecurrentModelConfig(),
PosteriorModelConfig(), RecurrentTrainConfig()), and the baselines on the same wrist model, from
the first full window of H = 60 samples as LSTM-Pos and from H = 15 (a quarter second). Reports,
on the test split, the mean error at 25 / 50 / 75 % of each reach's motion (its own onset and
end; LSTM-Pos has nothing before its first window, H = 60 samples = 1 s), at t = 1 s, over the
episode, and the earliest time from onset from which the mean stays below 87.5 mm; the stateful
models' cost of one online step (ONNX Runtime, one thread) early and late in a long stream; for
the posterior models, the true cell's top-1 / top-3 share against phase and the share of test
targets in the 50 % and 90 % regions. Every figure is a mean over the seeds with a 95 %
t-interval; the findings are computed from them.

    python benchmarks/bench_recurrent.py [--seeds 3] [--wrist-kind armvec] [--cache DIR] [--print-only] [--report-only]

``--wrist-kind armvec``: every target model and baseline reads the best wrist model instead (armvec
as imureach.train.default_models trains it, 8 epochs: in the mount's frames, each donning's mount
fitted, every-epoch selection), reported in its own section (``recurrent-armvec``).

``--cache DIR`` keeps every checkpoint (DIR/seedN/NAME) and reuses those there: a rerun reports
without training again (the table then has no training time for them).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import write_section  # noqa: E402
from bench_wrist_budget import interval  # noqa: E402

from imureach.eval.evaluate import Evaluation, evaluate_baselines, evaluate_checkpoint  # noqa: E402
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint  # noqa: E402
from imureach.models.export import export_onnx  # noqa: E402
from imureach.models.posterior import PosteriorModelConfig  # noqa: E402
from imureach.models.recurrent import RecurrentModelConfig  # noqa: E402
from imureach.models.registry import model_kind  # noqa: E402
from imureach.sim.config import SimulatorConfig  # noqa: E402
from imureach.sim.simulator import run_simulation, to_dataset  # noqa: E402
from imureach.stream.runtime import make_runtime  # noqa: E402
from imureach.train.data import episode_arrays  # noqa: E402
from imureach.train.default_models import train_wrist_kind  # noqa: E402
from imureach.train.recurrent import RecurrentTrainConfig, train_recurrent  # noqa: E402
from imureach.train.target import TargetTrainConfig, train_target  # noqa: E402
from imureach.train.wrist import WristTrainConfig  # noqa: E402

NAME = "recurrent"
# the quick wrist model every target model of a seed reads: its section, and the report's words for it
WRIST_KINDS = {"wrist": (NAME, "the paper's MLP, 8 epochs"),
               "armvec": (f"{NAME}-armvec", "the best wrist model, armvec in the mount's frames, 8 epochs")}
PHASES = (25.0, 50.0, 75.0)
FROM_PHASE = tuple(float(p) for p in range(25, 101, 5))  # "at every phase from 25 % on"
# on raw channels and positions: the better input of both (one seed: the recurrent model at t = 1 s
# 76.1 mm against 81.7 on positions alone, the posterior 82.0 against 93.2)
STATEFUL = (("recurrent_raw_positions", RecurrentModelConfig(input="raw+positions")),
            ("posterior_raw_positions", PosteriorModelConfig(input="raw+positions")))
BASELINES = ("mean_target", "min_jerk", "nearest_neighbour")
BASELINE_WINDOWS = (60, 15)  # samples before a baseline's first prediction
STREAM_STEPS = 2000  # 33 s at 60 Hz: far past the 2 s episodes


def _cached(folder: Path, name: str, train) -> tuple[Checkpoint, float]:
    """The checkpoint saved in ``folder/name``, else trained and saved there; training seconds (NaN: loaded)."""
    if (folder / name / "checkpoint.json").exists():
        return load_checkpoint(folder / name), math.nan
    started = time.perf_counter()
    checkpoint = train()
    seconds = time.perf_counter() - started
    return load_checkpoint(save_checkpoint(checkpoint, folder / name)), seconds


def _finite(value) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _row(result: Evaluation, seconds: float = math.nan, parameters: int | None = None) -> dict:
    """One table row; None where a figure does not exist (no prediction yet, a model loaded from the cache)."""
    summary = result.summary
    return {"name": result.name, "mean_mm": summary.mean_mm, "t1_mm": _finite(summary.at_times_mm.get("1")),
            **{f"phase{p:g}_mm": _finite(summary.at_phase_mm(p)) for p in FROM_PHASE},
            **{f"phase{p:g}_covered": summary.by_phase_covered[summary.phase_pct.index(p)] for p in FROM_PHASE},
            "good_phase_pct": summary.earliest_phase_pct.get("87.5"),
            "good_from_onset_s": summary.earliest_from_onset_s.get("87.5"),
            "train_seconds": _finite(seconds), "parameters": parameters,
            **({"posterior": result.info["posterior"]} if "posterior" in result.info else {})}


def step_cost_us(checkpoint: Checkpoint) -> dict:
    """Microseconds per online step (push and predict) of a stream of STREAM_STEPS samples, on ONNX
    Runtime with one thread, over its first and its last 200 steps: wall-clock p50 and p99, and the
    process's CPU time per step (what the step costs, without the waits of a loaded machine)."""
    export_onnx(checkpoint)
    kind, config = model_kind(checkpoint.kind), checkpoint.model.config
    n_inputs = kind.n_inputs(config, checkpoint.channels)
    stepper = kind.stepper(make_runtime("onnx", checkpoint, checkpoint.path, 1), config, n_inputs, 60)
    values = np.random.default_rng(0).standard_normal((STREAM_STEPS, n_inputs)).astype(np.float32)
    stepper.start(0)
    wall, cpu = [], []
    for value in values:
        started, started_cpu = time.perf_counter(), time.process_time()
        stepper.push(value)
        stepper.predict()
        wall.append(1e6 * (time.perf_counter() - started))
        cpu.append(1e6 * (time.process_time() - started_cpu))
    wall, cpu = np.array(wall), np.array(cpu)
    parts = (("first", slice(0, 200)), ("last", slice(-200, None)))
    return {**{f"{part}_p{q}": float(np.percentile(wall[s], q)) for part, s in parts for q in (50, 99)},
            **{f"{part}_cpu": float(cpu[s].mean()) for part, s in parts}}


def _seed(dataset, seed: int, cache: Path, wrist_kind: str) -> dict:
    folder = cache / (f"seed{seed}" if wrist_kind == "wrist" else f"{wrist_kind}-seed{seed}")  # never mixed
    wrist, _ = _cached(folder, wrist_kind, lambda: train_wrist_kind(dataset, wrist_kind,
                                                                    WristTrainConfig(epochs=8, seed=seed),
                                                                    progress=False))
    lstm, lstm_s = _cached(folder, "lstm_pos", lambda: train_target(dataset, wrist, train_config=TargetTrainConfig(
        seed=seed), progress=False))
    rows = [_row(evaluate_checkpoint(wrist, dataset), parameters=wrist.parameter_count),
            _row(evaluate_checkpoint(lstm, dataset), lstm_s, lstm.parameter_count)]
    cost = {}
    for name, config in STATEFUL:
        model, seconds = _cached(folder, name, lambda: train_recurrent(
            dataset, wrist, config, RecurrentTrainConfig(seed=seed), progress=False))
        rows.append(_row(evaluate_checkpoint(model, dataset), seconds, model.parameter_count))
        cost[rows[-1]["name"]] = step_cost_us(model)
    for window in BASELINE_WINDOWS:  # as LSTM-Pos, and from a quarter second on
        rows += [_row(dataclasses.replace(r, name=f"{r.name} (H = {window})"))
                 for r in evaluate_baselines(dataset, wrist, window=window, include_filter_fk=False)
                 if r.name in BASELINES]
    for row in rows:
        print(f"seed {seed}: {row['name']}: " + ", ".join(f"{k} {v:.1f}" for k, v in row.items()
                                                           if isinstance(v, float)), flush=True)
    return {"seed": seed, "rows": rows, "step_cost_us": cost}


def measure(seeds: list[int], cache: Path, wrist_kind: str = "wrist") -> dict:
    torch.set_num_threads(1)
    config = SimulatorConfig()
    dataset = to_dataset(run_simulation(config))
    test = dataset.episodes("test")
    onset_end = dataset.frames(("onset_s", "motion_end_s"), "test")[:, 0]
    return {"seeds": seeds, "simulator_seed": config.seed, "wrist_kind": wrist_kind,
            "episodes": {split: int(n) for split, n in dataset.meta.splits.items()},
            "test_motion_end_s_median": float(np.median(onset_end[:, 1])), "test_episodes": len(test.session),
            "frames": int(episode_arrays(dataset, "test").imu.shape[1]),
            "runs": [_seed(dataset, seed, cache, wrist_kind) for seed in seeds]}


# --- the report ---------------------------------------------------------------------------------


def _mm(value) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.1f}"


def _covered(share: float) -> str:
    """The share of reaches predicted by then, where not all are (the mean is over those)."""
    return "" if share >= 1.0 or share == 0.0 else f" ({100 * share:.0f} %)"


def _good(row: dict) -> str:
    pct, onset_s = row["good_phase_pct"], row["good_from_onset_s"]
    return ("never" if pct is None else f"{pct:g} %") + " / " + ("never" if onset_s is None else f"{onset_s:.2f} s")


def _by_name(results: dict) -> dict[str, list[dict]]:
    """Each model's rows, one per seed, in the first seed's order."""
    names = [row["name"] for row in results["runs"][0]["rows"]]
    return {name: [next(r for r in run["rows"] if r["name"] == name) for run in results["runs"]] for name in names}


def _ci(values: list) -> str:
    """'81.7 [79.0, 84.4]' over the seeds; '-' where a seed has no value."""
    if any(v is None for v in values):
        return "-"
    summary = interval(values)
    if summary["low"] is None:
        return f"{summary['mean']:.1f}"
    return f"{summary['mean']:.1f} [{summary['low']:.1f}, {summary['high']:.1f}]"


def _share_ci(values: list) -> str:
    summary = interval([100 * v for v in values])
    if summary["low"] is None:
        return f"{summary['mean']:.0f} %"
    return f"{summary['mean']:.0f} % [{summary['low']:.0f}, {summary['high']:.0f}]"


def _good_seeds(rows: list[dict]) -> str:
    """The earliest time from onset from which the mean stays below 87.5 mm: mean over the seeds, or
    in how many seeds it never does."""
    times = [r["good_from_onset_s"] for r in rows]
    if any(t is None for t in times):
        return f"never in {sum(t is None for t in times)} of {len(times)} seeds"
    return _ci(times) + " s"


def _below_baselines(model: list[dict], baselines: dict[str, list[dict]]) -> tuple[list[str], list[str]]:
    """The phases (from 25 % on) where the model is below every baseline that predicts every reach
    by then, paired by seed with the whole 95 % interval of the difference below zero; and those
    where it is not."""
    below, not_below = [], []
    for p in FROM_PHASE:
        key, covered = f"phase{p:g}_mm", f"phase{p:g}_covered"
        compared = [rows for rows in baselines.values()
                    if all(r[key] is not None and r[covered] == 1.0 for r in rows)]
        differences = [interval([m[key] - b[key] for m, b in zip(model, rows)]) for rows in compared]
        beaten = all((d["high"] if d["high"] is not None else d["mean"]) < 0 for d in differences)
        (below if beaten else not_below).append(f"{p:g} %")
    return below, not_below


def findings(results: dict) -> list[str]:
    """Sentences computed from the numbers: the issue's goals for each stateful model."""
    rows = _by_name(results)
    lstm = next(v for k, v in rows.items() if k.startswith("lstm_pos"))
    baselines = {k: v for k, v in rows.items() if k.split(" ")[0] in ("min_jerk", "nearest_neighbour")}
    lines = []
    for name, model in rows.items():
        if not name.startswith(("recurrent", "posterior")):
            continue
        below, not_below = _below_baselines(model, baselines)
        ratio = interval([m["t1_mm"] / lstm_row["t1_mm"] for m, lstm_row in zip(model, lstm)])
        high = ratio["high"] if ratio["high"] is not None else ratio["mean"]
        verdict = "met" if high <= 0.8 else ("met on the mean only" if ratio["mean"] <= 0.8 else "not met")
        lines.append(
            f"- {name}: below min_jerk and nearest_neighbour (every variant that predicts every reach by then, "
            f"paired by seed) at {len(below)} of {len(FROM_PHASE)} phases from 25 % on"
            + (f" (not at {', '.join(not_below)})" if not_below else " (all)")
            + f"; at t = 1 s {ratio['mean']:.2f} x LSTM-Pos"
            + (f" [{ratio['low']:.2f}, {ratio['high']:.2f}]" if ratio["low"] is not None else "")
            + f" (goal at most 0.8: {verdict}); below 87.5 mm from {_good_seeds(model)} after onset, LSTM-Pos "
            f"from {_good_seeds(lstm)}.")
        if "posterior" in model[0]:
            pooled = [m["posterior"]["regions"]["pooled"] for m in model]
            ninety = interval([100 * p[1] for p in pooled])
            inside = 85 <= ninety["mean"] <= 95
            lines.append(f"  Its 90 % regions hold {_share_ci([p[1] for p in pooled])} of the test targets "
                         f"(goal 85-95 %: {'met' if inside else 'not met'}), its 50 % regions "
                         f"{_share_ci([p[0] for p in pooled])}.")
    return lines


def _posterior_table(rows: dict[str, list[dict]]) -> list[str]:
    shown = [name for name, model in rows.items() if "posterior" in model[0]]
    if not shown:
        return []
    model = rows[shown[0]][0]["posterior"]
    phases = model["regions"]["phase_pct"]
    lines = ["", "The posterior models' distributions on the test split (means over the seeds [95 % interval]): "
             "the true cell the most probable (top-1) or among the three most probable (top-3) at a share of "
             "the motion, and the share of the test targets inside the 50 % and 90 % regions at that share "
             "(pooled: over the four).", "",
             "| model | " + " | ".join(f"top-1 / top-3 at {p:g} %" for p in phases)
             + " | " + " | ".join(f"50 % / 90 % regions at {p:g} %" for p in phases) + " | pooled |",
             "|---|" + "---|" * (2 * len(phases) + 1)]
    for name in shown:
        scores = [r["posterior"] for r in rows[name]]
        tops = []
        for p in phases:
            k = scores[0]["cells"]["phase_pct"].index(p)
            tops.append(f"{_share_ci([s['cells']['top1'][k] for s in scores])} / "
                        f"{_share_ci([s['cells']['top3'][k] for s in scores])}")
        regions = [f"{_share_ci([s['regions']['coverage'][k][0] for s in scores])} / "
                   f"{_share_ci([s['regions']['coverage'][k][1] for s in scores])}" for k in range(len(phases))]
        pooled = (f"{_share_ci([s['regions']['pooled'][0] for s in scores])} / "
                  f"{_share_ci([s['regions']['pooled'][1] for s in scores])}")
        lines.append(f"| {name} | " + " | ".join(tops) + " | " + " | ".join(regions) + f" | {pooled} |")
    return lines


def report(results: dict) -> str:
    episodes, end_s, seeds = results["episodes"], results["test_motion_end_s_median"], results["seeds"]
    rows = _by_name(results)
    wrist = WRIST_KINDS[results.get("wrist_kind", "wrist")][1]
    lines = [f"One campaign (SimulatorConfig(), {episodes['train']} training / {episodes['test']} test reaches, "
             f"median motion end {end_s:.2f} s from the episode's start), training seeds {seeds} (each seed "
             "trains every model again: the wrist model too); mean over the seeds [95 % t-interval]. "
             f"Every target model and baseline of a seed reads that seed's quick wrist model ({wrist}; first "
             "row: its own wrist error). Mean error (mm) on the test split at a share of each "
             "reach's motion (from its own onset to its motion end), at t = 1 s, and over the episode (the frames "
             "each model predicts); the earliest time from onset from which the mean stays below 87.5 mm. "
             "LSTM-Pos and the baselines with H = 60 predict from their first full window (1 s) on, the "
             "baselines with H = 15 from 0.25 s: before that they have no value (-), and a mean over part of "
             "the reaches gives the share they cover (first seed).", "",
             "| model | 25 % | 50 % | 75 % | t = 1 s | episode | below 87.5 mm from onset | parameters | "
             "training (s, first seed) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, model in rows.items():
        phases = " | ".join(_ci([r[f"phase{p:g}_mm"] for r in model]) + _covered(model[0][f"phase{p:g}_covered"])
                            for p in PHASES)
        lines.append(f"| {name} | {phases} | {_ci([r['t1_mm'] for r in model])} | "
                     f"{_ci([r['mean_mm'] for r in model])} | {_good_seeds(model)} | {model[0]['parameters'] or '-'} "
                     f"| {_mm(model[0]['train_seconds'])} |")
    lines += _posterior_table(rows)
    lines += ["", "**Findings** (computed from the figures above):", "", *findings(results)]
    lines += ["", f"Cost of one online step of the stateful models (push and predict, ONNX Runtime, one thread), "
              f"over the first and the last 200 steps of a {STREAM_STEPS}-sample stream, µs, first seed: "
              "wall-clock p50 and p99 (on a loaded machine p99 measures the waits for a core), and CPU time per "
              "step:", "",
              "| model | first p50 | first p99 | first CPU | last p50 | last p99 | last CPU |",
              "|---|---|---|---|---|---|---|"]
    for name, cost in results["runs"][0]["step_cost_us"].items():
        lines.append(f"| {name} | " + " | ".join(f"{cost[f'{part}_{what}']:.0f}" for part in ("first", "last")
                                                  for what in ("p50", "p99", "cpu")) + " |")
    return "\n".join(lines) + "\n"


def _replot(path: Path) -> dict:
    """The results a previous run wrote (benchmarks/results/recurrent.json), to report again."""
    return json.loads(path.read_text())["results"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=1, help="training seeds (0 .. N-1); the table shows the first")
    parser.add_argument("--wrist-kind", choices=sorted(WRIST_KINDS), default="wrist",
                        help="the wrist model the target models read: the paper's MLP (default) or the best, armvec")
    parser.add_argument("--cache", type=Path, help="folder of saved checkpoints to reuse (and to save into)")
    parser.add_argument("--print-only", action="store_true", help="print the section; write nothing")
    parser.add_argument("--report-only", action="store_true",
                        help="report again from benchmarks/results/recurrent.json, training nothing")
    args = parser.parse_args()
    name = WRIST_KINDS[args.wrist_kind][0]
    if args.report_only:
        results = _replot(Path(__file__).resolve().parent / "results" / f"{name}.json")
    elif args.cache is not None:
        results = measure(list(range(args.seeds)), args.cache, args.wrist_kind)
    else:
        with tempfile.TemporaryDirectory() as folder:
            results = measure(list(range(args.seeds)), Path(folder), args.wrist_kind)
    body = report(results)
    print(body)
    if not args.print_only:
        flag = "" if args.wrist_kind == "wrist" else f" --wrist-kind {args.wrist_kind}"
        write_section(name, f"python benchmarks/bench_recurrent.py --seeds {args.seeds}{flag}", body, results)


if __name__ == "__main__":
    main()
