"""People never seen in training: the armvec model with the body as input, trained on a population.

Three trainings per seed, each the armvec model (arm vector + shoulder head) trained as the best
wrist model is (imureach.train.default_models.best_wrist_training: WristTrainConfig, the reverse
curriculum, in the mount's frames, 'every_epoch' selection): on the default
campaign (p1 alone, as the paper trains), on the population campaign (24 simulated bodies, 1,008
training reaches) without body inputs, and on the same population with each participant's height
and segment lengths as inputs. All three are tested on the same reaches of the paper's three
participants as the rendezvous study draws them (imureach.sim.reaches.study_campaign: the training
campaign's band, each person's stance scaled by arm length; 84 reaches each, simulator seeds
other than the training campaigns'), p2 and p3 never in any training set, and, for the population
models, on the population's own test reaches. Per participant: the arm-vector error, the wrist error with the
model's own shoulder estimate, its vertical bias (mean z error, mm; + too high) and the shoulder
estimate's vertical bias. Each model is given each participant's body where it takes one.

    python benchmarks/bench_bodies.py [--seeds 3] [--epochs N] [--threads 1] [--print-only]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import run_training_benchmark  # noqa: E402
from bench_wrist_budget import interval  # noqa: E402

from imureach.data.dataset import Dataset  # noqa: E402
from imureach.models.armvec import ArmVecModelConfig  # noqa: E402
from imureach.models.inference import predict_separated  # noqa: E402
from imureach.sim.campaigns import campaign  # noqa: E402
from imureach.sim.reaches import study_campaign  # noqa: E402
from imureach.sim.simulator import simulate_dataset  # noqa: E402
from imureach.train.armvec import SHOULDER, train_armvec  # noqa: E402
from imureach.train.data import episode_arrays  # noqa: E402
from imureach.train.default_models import BEST_MOUNT_FRAME, best_wrist_training  # noqa: E402
from imureach.train.wrist import WristTrainConfig  # noqa: E402

PAPER = ("p1", "p2", "p3")
GOAL_BIAS_MM, GOAL_ARM_RATIO = 20.0, 1.2  # vertical bias of p2 and p3; their arm-vector error over p1's
MODELS = {  # name -> (training campaign, body inputs)
    "p1 only": ("full", False),
    "population": ("population", False),
    "population + body": ("population", True),
}


def paper_people(reaches: int = 84, seed: int = 100) -> dict[str, Dataset]:
    """Test reaches of p1, p2 and p3 as the rendezvous study draws them (the training band)."""
    return {name: simulate_dataset(study_campaign(name, reaches, seed + i)) for i, name in enumerate(PAPER)}


def per_person(checkpoint, dataset: Dataset, measures: bool = False) -> dict[str, dict]:
    """For each participant of the test split: errors and vertical biases (mm) of the model given
    each episode's body; with ``measures``, corrected by them as `--body` or a measured profile
    corrects a model without body inputs (imureach.calibration.apply: the arm vector scaled by
    their arm over the training body's, the shoulder raised by their height's difference)."""
    test = episode_arrays(dataset, "test")
    shoulder = dataset.frames(SHOULDER, "test")
    own, arm = predict_separated(checkpoint, test.imu, body=test.body_m, session=test.donnings)
    if measures:
        own, arm = _measured(checkpoint, test, own, arm)
    figures = {}
    for name in np.unique(test.participant):
        e = test.participant == name
        wrist_error = 1000 * (own[e] - test.wrist[e])
        shoulder_error = 1000 * (own[e] - arm[e] - shoulder[e])
        figures[str(name)] = {
            "arm_vector_mm": float(np.linalg.norm(1000 * (arm[e] - (test.wrist[e] - shoulder[e])), axis=-1).mean()),
            "wrist_mm": float(np.linalg.norm(wrist_error, axis=-1).mean()),
            "vertical_bias_mm": float(wrist_error[..., 2].mean()),
            "shoulder_vertical_bias_mm": float(shoulder_error[..., 2].mean()),
            "episodes": int(e.sum()),
        }
    return figures


def _measured(checkpoint, test, own: np.ndarray, arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from imureach.calibration.apply import arm_scale_for, height_shift_for

    own, arm = own.copy(), arm.copy()
    for name in np.unique(test.participant):
        e = test.participant == name
        body = test.body_m[e][0].astype(np.float64)
        scaled = arm[e] * arm_scale_for(checkpoint, body)
        own[e] = own[e] - arm[e] + height_shift_for(checkpoint, body) + scaled
        arm[e] = scaled
    return own, arm


def _population_summary(figures: dict[str, dict]) -> dict:
    bodies = [f for name, f in figures.items() if name not in PAPER]
    return {key: float(np.mean([f[key] for f in bodies])) for key in bodies[0] if key != "episodes"}


def measure(seeds: list[int], epochs: int, threads: int) -> dict:
    started = time.perf_counter()
    data = {name: simulate_dataset(campaign(name)) for name in ("full", "population")}
    people = paper_people()
    runs = {name: [] for name in MODELS}  # and "<model> + measures" for each model without body inputs
    for seed in seeds:
        for name, (training, body) in MODELS.items():
            begun = time.perf_counter()
            config = ArmVecModelConfig(body_inputs=body, mount_frame=BEST_MOUNT_FRAME)
            train = best_wrist_training(WristTrainConfig(seed=seed, epochs=epochs))
            checkpoint = train_armvec(data[training], config, train, progress=False)
            paper = {p: per_person(checkpoint, people[p])[p] for p in PAPER}
            run = {"seed": seed, "status": checkpoint.metrics["status"], "paper": paper,
                   "train_seconds": time.perf_counter() - begun}
            if not body:  # the same model corrected by each person's measures, as a run time given them does
                measured = {p: per_person(checkpoint, people[p], measures=True)[p] for p in PAPER}
                runs.setdefault(f"{name} + measures", []).append({**run, "paper": measured})
            if training == "population":
                run["population"] = _population_summary(per_person(checkpoint, data["population"]))
            runs[name].append(run)
            print(f"seed {seed} {name}: " + "; ".join(
                f"{p} arm {paper[p]['arm_vector_mm']:.1f}, wrist {paper[p]['wrist_mm']:.1f}, "
                f"z bias {paper[p]['vertical_bias_mm']:+.1f}" for p in PAPER)
                + f" ({run['train_seconds']:.0f} s)", flush=True)
    return {"seeds": seeds, "epochs": epochs, "threads": threads, "runs": runs,
            "summary": {name: summarize(model_runs) for name, model_runs in runs.items()},
            "episodes": {"full": dict(data["full"].meta.splits), "population": dict(data["population"].meta.splits),
                         "paper": {p: dict(d.meta.splits) for p, d in people.items()}},
            "bodies": len(data["population"].meta.participants) - 2,
            "total_seconds": time.perf_counter() - started}


def summarize(model_runs: list[dict]) -> dict:
    """Intervals across seeds of every per-participant figure, and p2's and p3's arm error over p1's."""
    keys = ("arm_vector_mm", "wrist_mm", "vertical_bias_mm", "shoulder_vertical_bias_mm")
    summary = {p: {k: interval([r["paper"][p][k] for r in model_runs]) for k in keys} for p in PAPER}
    for p in ("p2", "p3"):
        summary[p]["arm_over_p1"] = interval([r["paper"][p]["arm_vector_mm"] / r["paper"]["p1"]["arm_vector_mm"]
                                              for r in model_runs])
    if "population" in model_runs[0]:
        summary["population"] = {k: interval([r["population"][k] for r in model_runs]) for k in keys}
    return summary


# --- the report ---------------------------------------------------------------------------------


def fmt(entry: dict, signed: bool = False) -> str:
    value = f"{entry['mean']:+.1f}" if signed else f"{entry['mean']:.1f}"
    if entry["low"] is None:
        return value
    return f"{value} [{entry['low']:.1f}, {entry['high']:.1f}]"


def _table(summary: dict) -> list[str]:
    rows = ["| model | who | arm vector (mm) | wrist, own shoulder (mm) | wrist z bias (mm) | shoulder z bias (mm) |",
            "|---|---|---:|---:|---:|---:|"]
    for name, entry in summary.items():
        for who in (*PAPER, "population"):
            if who in entry:
                e = entry[who]
                rows.append(f"| {name} | {who} | {fmt(e['arm_vector_mm'])} | {fmt(e['wrist_mm'])} | "
                            f"{fmt(e['vertical_bias_mm'], True)} | {fmt(e['shoulder_vertical_bias_mm'], True)} |")
    return rows


def _verdict(entry: dict, goal: float, absolute: bool = False) -> str:
    value = abs(entry["mean"]) if absolute else entry["mean"]
    bound = max(abs(entry["low"]), abs(entry["high"])) if absolute and entry["low"] is not None else entry["high"]
    if value > goal:
        return f"not met ({value:.2f} against {goal:g})"
    if bound is not None and bound <= goal:
        return "met (the whole interval)"
    return "met on the mean, not by the whole interval"


GOAL_MODELS = ("population + body", "p1 only + measures")  # the body given as the model's inputs, or as measures


def goal_lines(summary: dict) -> list[str]:
    lines = []
    for model in GOAL_MODELS:
        best = summary[model]
        for p in ("p2", "p3"):
            lines.append(
                f"- {model}, {p}: vertical bias at most {GOAL_BIAS_MM:g} mm: {fmt(best[p]['vertical_bias_mm'], True)} "
                f"mm, {_verdict(best[p]['vertical_bias_mm'], GOAL_BIAS_MM, absolute=True)}; arm-vector error at most "
                f"{GOAL_ARM_RATIO:g} x p1's: {fmt(best[p]['arm_over_p1'])} x, "
                f"{_verdict(best[p]['arm_over_p1'], GOAL_ARM_RATIO)}.")
    return lines


def finding_lines(summary: dict) -> list[str]:
    """What the numbers say: how much the population and the body inputs move p2's and p3's bias."""
    lines = []
    for p in ("p2", "p3"):
        biases = {name: summary[name][p]["vertical_bias_mm"]["mean"] for name in MODELS}
        change = abs(biases["population + body"]) - abs(biases["population"])
        lines.append(f"- {p}'s vertical bias: " + ", ".join(f"{name} {b:+.1f} mm" for name, b in biases.items())
                     + f"; the body inputs change its size by {change:+.1f} mm against the same population"
                     " without them.")
    return lines


def report(results: dict) -> str:
    summary = results["summary"]
    statuses = [r["status"] for runs in results["runs"].values() for r in runs]
    return "\n".join([
        f"armvec models (default sizes, {results['epochs']} epochs, in the mount's frames, every-epoch selection, "
        f"{len(results['seeds'])} training seeds) trained on p1 alone ({results['episodes']['full']['train']} "
        f"reaches), on {results['bodies']} simulated bodies ({results['episodes']['population']['train']} reaches), "
        "and on the same bodies with each one's height and segment lengths as inputs; each model without body "
        "inputs also corrected by each person's measures (*+ measures*: the arm vector scaled by their arm over the "
        "training body's, the shoulder raised by 0.818 of their height's difference, as `--body` or a measured "
        "profile does at run time); tested on "
        f"{results['episodes']['paper']['p1']['test']} reaches each of p1, p2 and p3 (as the rendezvous study draws "
        "them; p2 and p3 never trained on), and on the population's own test reaches (mean over its bodies). "
        "Errors: mean over all frames, mm "
        "[95 % t-interval across seeds]; biases: mean z error (+: too high). "
        f"{sum(s == 'complete' for s in statuses)} of {len(statuses)} runs completed the curriculum.",
        "",
        *_table(summary),
        "",
        "Against the goals (the body as the model's inputs, and as measures correcting the model trained on p1):",
        *goal_lines(summary),
        "",
        *finding_lines(summary),
        "",
        f"Total time {results['total_seconds'] / 60:.0f} min.",
    ])


def main() -> None:
    run_training_benchmark("wrist-bodies", "bench_bodies.py", __doc__.splitlines()[0], measure, report)


if __name__ == "__main__":
    main()
