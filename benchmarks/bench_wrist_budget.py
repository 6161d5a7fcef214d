"""Error budget of the paper's wrist MLP: where its test error comes from.

Trains and tests the wrist MLP (default feature set, model and training config, reverse
curriculum) on the default simulated campaign and on variants with one factor removed at a time,
each built from the simulator's config dataclasses with the simulator seed fixed (every model of a
condition sees the same data; the training seed varies). Beside it, oracles without training: the
wrist from the arm's kinematics, wrist = shoulder + l_u u + l_f f, with the segment directions u, f
from the motion-capture markers or from the bands' true orientations (nominal mount, so donning
errors remain), and the true or the training split's mean shoulder; and an MLP trained on the arm
vector (wrist - shoulder). Then a difficulty sweep over the stance spread.

    python benchmarks/bench_wrist_budget.py [--seeds 3] [--epochs N] [--threads 1] [--print-only]
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow as pa
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import run_training_benchmark  # noqa: E402

from imureach.data.dataset import Dataset  # noqa: E402
from imureach.data.schema import AXES  # noqa: E402
from imureach.eval.evaluate import evaluate_checkpoint  # noqa: E402
from imureach.eval.metrics import errors_mm  # noqa: E402
from imureach.models.inference import predict_wrist  # noqa: E402
from imureach.models.wrist import WristModelConfig  # noqa: E402
from imureach.sim.config import ImuConfig, SimulatorConfig, StanceConfig  # noqa: E402
from imureach.sim.imu import _NOMINAL_MOUNT  # noqa: E402
from imureach.sim.rotations import from_quat_wxyz  # noqa: E402
from imureach.sim.simulator import Simulation, run_simulation, to_dataset  # noqa: E402
from imureach.train.data import episode_arrays  # noqa: E402
from imureach.train.wrist import WristTrainConfig, train_wrist  # noqa: E402

SWEEP_SCALES = (0.0, 0.5, 1.0, 1.5)


@dataclass(frozen=True)
class Condition:
    key: str
    label: str
    config: SimulatorConfig


def _midpoint(bounds: tuple[float, float]) -> tuple[float, float]:
    middle = 0.5 * (bounds[0] + bounds[1])
    return (middle, middle)


def _about_midpoint(bounds: tuple[float, float], scale: float) -> tuple[float, float]:
    middle, half = 0.5 * (bounds[0] + bounds[1]), 0.5 * (bounds[1] - bounds[0])
    return (middle - scale * half, middle + scale * half)


def only_stance(stance: StanceConfig, name: str) -> StanceConfig:
    return replace(stance, p_facing=float(name == "facing"), p_turned=float(name == "turned"),
                   p_sitting=float(name == "sitting"))


def fixed_shoulder(stance: StanceConfig) -> StanceConfig:
    """Facing only, no yaw (so turned_backoff_m has no effect), distance and lateral at their midpoints."""
    return replace(only_stance(stance, "facing"), facing_yaw_std_deg=0.0,
                   shoulder_distance_m=_midpoint(stance.shoulder_distance_m),
                   shoulder_lateral_m=_midpoint(stance.shoulder_lateral_m))


def scaled_stance(stance: StanceConfig, scale: float) -> StanceConfig:
    """The stance spread (distance and lateral ranges about their midpoints, turned back-off, facing yaw) x scale."""
    return replace(stance, shoulder_distance_m=_about_midpoint(stance.shoulder_distance_m, scale),
                   shoulder_lateral_m=_about_midpoint(stance.shoulder_lateral_m, scale),
                   turned_backoff_m=stance.turned_backoff_m * scale,
                   facing_yaw_std_deg=stance.facing_yaw_std_deg * scale)


def budget_conditions(base: SimulatorConfig) -> list[Condition]:
    no_donning = replace(base.donning, axial_std_deg=0.0, tilt_std_deg=0.0, shift_std_m=0.0)
    return [
        Condition("default", "default campaign", base),
        Condition("ideal_sensors", "ideal sensors", replace(base, imu=ImuConfig(enabled=False))),
        Condition("no_donning", "no donning variation", replace(base, donning=no_donning)),
        Condition("shoulder_fixed", "shoulder fixed", replace(base, stance=fixed_shoulder(base.stance))),
        *(Condition(f"{name}_only", f"{name} only", replace(base, stance=only_stance(base.stance, name)))
          for name in ("facing", "turned", "sitting")),
    ]


def sweep_conditions(base: SimulatorConfig) -> list[Condition]:
    return [Condition("default" if scale == 1.0 else f"spread_{scale:g}", f"stance spread x {scale:g}",
                      replace(base, stance=scaled_stance(base.stance, scale))) for scale in SWEEP_SCALES]


# --- figures ------------------------------------------------------------------------------------


def interval(values: list[float]) -> dict:
    """Mean and 95 % t-interval across seeds (None where one value gives no interval)."""
    array = np.asarray(values, dtype=float)
    mean = float(array.mean())
    if len(array) < 2:
        return {"mean": mean, "low": None, "high": None, "n": int(len(array))}
    half = float(stats.t.ppf(0.975, len(array) - 1) * array.std(ddof=1) / math.sqrt(len(array)))
    return {"mean": mean, "low": mean - half, "high": mean + half, "n": int(len(array))}


def arm_lengths(dataset: Dataset, split: str) -> tuple[np.ndarray, np.ndarray]:
    """(E, 1, 1) upper-arm and forearm lengths of each episode's participant, m."""
    people = {p.name: p for p in dataset.meta.participants}
    names = dataset.episodes(split).participant
    upper = np.array([people[n].upper_arm_m for n in names])[:, None, None]
    fore = np.array([people[n].forearm_m for n in names])[:, None, None]
    return upper, fore


def _markers(dataset: Dataset, name: str, split: str) -> np.ndarray:
    return dataset.frames(tuple(f"{name}_{a}" for a in AXES), split).astype(np.float64)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def band_segment_axis(dataset: Dataset, band: str, split: str) -> np.ndarray:
    """(E, T, 3) the segment's axis as the band's true orientation gives it, through the nominal mount."""
    quats = dataset.frames(tuple(f"{band}_quat_{c}" for c in "wxyz"), split)
    segment = from_quat_wxyz(quats) @ _NOMINAL_MOUNT.T  # sensor-to-board x (mount)^-1: segment to board
    return segment[..., :, 0]


def oracles(dataset: Dataset) -> dict[str, float]:
    """Test-split wrist errors (mm) of the arm's kinematics with oracle directions and shoulders."""
    shoulder, elbow, wrist = (_markers(dataset, m, "test") for m in ("shoulder", "elbow", "wrist"))
    mean_shoulder = _markers(dataset, "shoulder", "train").reshape(-1, 3).mean(axis=0)
    l_u, l_f = arm_lengths(dataset, "test")
    directions = {
        "markers": (_unit(elbow - shoulder), _unit(wrist - elbow)),
        "bands": (band_segment_axis(dataset, "upper_arm", "test"), band_segment_axis(dataset, "wrist", "test")),
    }
    result = {}
    for source, (u, f) in directions.items():
        arm = l_u * u + l_f * f
        result[f"{source}_true_shoulder"] = float(errors_mm(shoulder + arm, wrist).mean())
        result[f"{source}_mean_shoulder"] = float(errors_mm(mean_shoulder + arm, wrist).mean())
    return result


def stance_facts(sim: Simulation) -> dict[str, float]:
    """How much the rest shoulder and the shoulder within a reach move (mm): what a condition leaves.

    A rest shoulder beyond the far end of the distance range was stepped back from the board (with
    the range collapsed, as in the shoulder-fixed condition, every step back is counted).
    """
    rest, far = sim.plan.shoulder_rest, sim.config.stance.shoulder_distance_m[1]
    moving = np.linalg.norm(sim.arm.shoulder - rest[:, None, :], axis=-1)
    step = np.clip(-(rest[:, 1] + far), 0.0, None)
    return {
        "rest_shoulder_spread_mm": float(1000 * np.linalg.norm(rest - rest.mean(axis=0), axis=1).mean()),
        "in_reach_shoulder_motion_mm": float(1000 * moving.mean()),
        "in_reach_shoulder_motion_max_mm": float(1000 * moving.max()),
        "stepped_back_fraction": float(np.mean(step > 1e-9)),
        "stepped_back_max_mm": float(1000 * step.max()),
    }


def arm_vector_dataset(dataset: Dataset) -> Dataset:
    """The same dataset with the wrist columns replaced by the arm vector, wrist - shoulder (m)."""
    table = dataset.table
    for axis in AXES:
        name = f"wrist_{axis}"
        vector = dataset.column(name).astype(np.float64) - dataset.column(f"shoulder_{axis}")
        table = table.set_column(table.column_names.index(name), name, pa.array(vector, type=pa.float32()))
    return Dataset(dataset.meta, table)


def _completed_at(history: list[dict]) -> int | None:
    """Index of the epoch that admitted the last frames (validation counts from there), or None."""
    return next((i for i, h in enumerate(history) if h["event"] == "completed"), None)


def _best_epoch(history: list[dict]) -> int | None:
    done = _completed_at(history)
    return None if done is None else int(min(history[done:], key=lambda h: h["val_mm"])["epoch"])


def train_and_test(dataset: Dataset, seed: int, epochs: int) -> tuple[dict, object]:
    started = time.perf_counter()
    checkpoint = train_wrist(dataset, WristModelConfig(), WristTrainConfig(seed=seed, epochs=epochs), progress=False)
    seconds = time.perf_counter() - started
    test = evaluate_checkpoint(checkpoint, dataset).summary
    return {"seed": seed, "test_mm": test.mean_mm, "test_std_mm": test.std_mm, "status": checkpoint.metrics["status"],
            "val_mm": checkpoint.metrics["val_mm"], "best_epoch": _best_epoch(checkpoint.history),
            "completed_epoch": None if _completed_at(checkpoint.history) is None
            else int(checkpoint.history[_completed_at(checkpoint.history)]["epoch"]),
            "fraction_reached": checkpoint.metrics["fraction_reached"],
            "train_seconds": seconds}, checkpoint


def run_condition(condition: Condition, seeds: list[int], epochs: int) -> dict:
    sim = run_simulation(condition.config)
    dataset = to_dataset(sim)
    runs = []
    for seed in seeds:
        run, _ = train_and_test(dataset, seed, epochs)
        runs.append(run)
        print(f"{condition.key} seed {seed}: {run['test_mm']:.1f} mm ({run['status']}, best epoch "
              f"{run['best_epoch']}, {run['train_seconds']:.0f} s)", flush=True)
    return {"label": condition.label, "runs": runs, "wrist_mm": interval([r["test_mm"] for r in runs]),
            "oracles_mm": oracles(dataset), "stance": stance_facts(sim),
            "episodes": {split: int(n) for split, n in dataset.meta.splits.items()}}


def run_arm_vector(config: SimulatorConfig, seeds: list[int], epochs: int) -> dict:
    """MLP on the arm-vector label (same inputs and training); its error, and with the mean shoulder added."""
    dataset = to_dataset(run_simulation(config))
    arm_dataset = arm_vector_dataset(dataset)
    test = episode_arrays(dataset, "test")
    mean_shoulder = _markers(dataset, "shoulder", "train").reshape(-1, 3).mean(axis=0)
    runs = []
    for seed in seeds:
        run, checkpoint = train_and_test(arm_dataset, seed, epochs)
        estimate = mean_shoulder + predict_wrist(checkpoint, test.imu)
        run["wrist_with_mean_shoulder_mm"] = float(errors_mm(estimate, test.wrist).mean())
        runs.append(run)
        print(f"arm vector seed {seed}: {run['test_mm']:.1f} mm; + mean shoulder "
              f"{run['wrist_with_mean_shoulder_mm']:.1f} mm ({run['status']}, {run['train_seconds']:.0f} s)",
              flush=True)
    return {"runs": runs, "arm_vector_mm": interval([r["test_mm"] for r in runs]),
            "wrist_with_mean_shoulder_mm": interval([r["wrist_with_mean_shoulder_mm"] for r in runs])}


def share(default: dict, condition: dict) -> dict:
    """Default error minus the condition's, paired by training seed, with its t-interval (mm)."""
    by_seed = {r["seed"]: r["test_mm"] for r in condition["runs"]}
    return interval([r["test_mm"] - by_seed[r["seed"]] for r in default["runs"]])


# --- the report ---------------------------------------------------------------------------------


def incomplete(condition: dict) -> str:
    """A table note where some of a condition's runs did not complete the curriculum."""
    bad = [r for r in condition["runs"] if r["status"] != "complete"]
    return f" ({len(bad)} of {len(condition['runs'])} incomplete)" if bad else ""


def fmt(entry: dict) -> str:
    if entry["low"] is None:
        return f"{entry['mean']:.1f}"
    return f"{entry['mean']:.1f} [{entry['low']:.1f}, {entry['high']:.1f}]"


def _excludes_zero(entry: dict) -> bool:
    return entry["low"] is not None and (entry["low"] > 0 or entry["high"] < 0)


def all_runs(results: dict) -> list[dict]:
    """Every training run once (the sweep's x 1 is the default's)."""
    sweep = [c for scale, c in results["sweep"].items() if scale != "1"]
    return [r for c in [*results["budget"].values(), results["arm_vector"], *sweep] for r in c["runs"]]


def _status_note(runs: list[dict], epochs: int) -> str:
    bad = [r for r in runs if r["status"] != "complete"]
    done = [r for r in runs if r["status"] == "complete"]
    text = (f"All {len(runs)} training runs completed the curriculum" if not bad else
            f"{len(bad)} of {len(runs)} training runs did not complete the curriculum within {epochs} epochs "
            "(scored on their last epoch's weights, trained on the earliest frames only)")
    if not done or "completed_epoch" not in done[0]:
        return text + "."
    completed = [r["completed_epoch"] for r in done]
    best = [r["best_epoch"] for r in done]
    last = sum(b == epochs for b in best)
    return (text + f"; the curriculum completed at epoch {min(completed)} to {max(completed)} and the best "
            f"validation epoch was {min(best)} to {max(best)} ({last} of {len(done)} runs at the last epoch, where "
            "more epochs might still have helped).")


def budget_table(budget: dict, shares: dict) -> list[str]:
    lines = ["| condition | wrist MLP, test (mm) | share of the default's error (mm) | kinematics: markers + mean "
             "shoulder (mm) | kinematics: bands + mean shoulder (mm) | kinematics: bands + true shoulder (mm) |",
             "|---|---:|---:|---:|---:|---:|"]
    for key, entry in budget.items():
        o = entry["oracles_mm"]
        cell = "-" if key == "default" else fmt(shares[key])
        lines.append(f"| {entry['label']} | {fmt(entry['wrist_mm'])}{incomplete(entry)} | {cell} | "
                     f"{o['markers_mean_shoulder']:.1f} | {o['bands_mean_shoulder']:.1f} | "
                     f"{o['bands_true_shoulder']:.1f} |")
    return lines


DISJOINT = ("ideal_sensors", "no_donning", "shoulder_fixed")  # factors that do not overlap


def share_sentences(budget: dict, shares: dict) -> list[str]:
    default = budget["default"]["wrist_mm"]["mean"]
    ranked = sorted(shares, key=lambda k: -shares[k]["mean"])
    lines = []
    for key in ranked:
        s = shares[key]
        direction = "lowers" if s["mean"] > 0 else "raises"
        certainty = "" if _excludes_zero(s) else " (the interval includes 0: not resolved with these seeds)"
        lines.append(f"- {budget[key]['label']}: {direction} the error by {abs(s['mean']):.1f} mm, "
                     f"{100 * abs(s['mean']) / default:.0f} % of the default's {default:.1f} mm{certainty}.")
    together = sum(shares[k]["mean"] for k in DISJOINT)
    lines.append(f"- The three factors that do not overlap ({', '.join(budget[k]['label'] for k in DISJOINT)}) "
                 f"account for {together:.1f} mm together, {100 * together / default:.0f} % of the default's error; "
                 f"the other {default - together:.1f} mm is in none of them alone (what the model makes of the "
                 "channels, the shoulder's motion within a reach, and the factors' interactions: errors are not "
                 "additive).")
    return lines


def _relation(difference: float) -> str:
    return f"{abs(difference):.1f} mm {'above' if difference > 0 else 'below'}"


def oracle_sentences(budget: dict, arm: dict) -> list[str]:
    d = budget["default"]
    o, mlp = d["oracles_mm"], d["wrist_mm"]["mean"]
    arm_mm, arm_shoulder = arm["arm_vector_mm"]["mean"], arm["wrist_with_mean_shoulder_mm"]["mean"]
    fixed = budget["shoulder_fixed"]
    fixed_mlp, fixed_kin = fixed["wrist_mm"]["mean"], fixed["oracles_mm"]["bands_mean_shoulder"]
    return [
        f"- The shoulder's place alone (perfect segment directions, the training mean shoulder) costs "
        f"{o['markers_mean_shoulder']:.1f} mm against the MLP's {mlp:.1f} mm (ratio "
        f"{o['markers_mean_shoulder'] / mlp:.2f}); the bands' true orientations through the nominal mount "
        f"with the true shoulder (the "
        f"donning tilt left) cost {o['bands_true_shoulder']:.1f} mm; both together {o['bands_mean_shoulder']:.1f} mm, "
        f"{_relation(o['bands_mean_shoulder'] - mlp)} the MLP.",
        f"- The same MLP trained on the arm vector predicts it to {fmt(arm['arm_vector_mm'])} mm, "
        f"{100 * arm_mm / mlp:.0f} % of its wrist error, against {o['bands_true_shoulder']:.1f} mm for the "
        f"kinematics with the true band orientations. Adding the training mean shoulder to that arm vector gives "
        f"{fmt(arm['wrist_with_mean_shoulder_mm'])} mm, {_relation(arm_shoulder - mlp)} the wrist MLP's {mlp:.1f} mm.",
        f"- With the shoulder fixed the MLP errs by {fmt(fixed['wrist_mm'])} mm; the kinematics with the bands' "
        f"orientations and the mean shoulder give {fixed_kin:.1f} mm there (the shoulder still moves "
        f"{fixed['oracles_mm']['markers_mean_shoulder']:.1f} mm from its mean), so the MLP is "
        f"{_relation(fixed_mlp - fixed_kin)} the kinematics with the bands' true orientations, against "
        f"{_relation(mlp - o['bands_mean_shoulder'])} them on the default campaign.",
    ]


def _inference_sentence(sweep: dict) -> str:
    below = [f"x {k}" for k, e in sweep.items() if e["wrist_mm"]["mean"] < e["oracles_mm"]["markers_mean_shoulder"]]
    if not below:
        return "At no spread is the MLP below a perfect arm with the mean shoulder."
    return (f"At {', '.join(below)} the MLP is below even a perfect arm with the mean shoulder, so it takes part of "
            "the shoulder's place from the arm's signals (the stance can show in the arm's posture and heading).")


def sweep_lines(sweep: dict, best: dict | None = None) -> list[str]:
    header = ("| stance spread | shoulder from its training mean (mm) | kinematics: bands + mean shoulder (mm) | "
              "paper's wrist MLP, test (mm) |")
    if best:
        header += " best model (armvec): wrist, own shoulder (mm) | its arm vector (mm) |"
    lines = [header, "|---:|---:|---:|---:|" + ("---:|---:|" if best else "")]
    for scale, entry in sweep.items():
        o = entry["oracles_mm"]
        row = (f"| x {scale} | {o['markers_mean_shoulder']:.1f} | {o['bands_mean_shoulder']:.1f} | "
               f"{fmt(entry['wrist_mm'])}{incomplete(entry)} |")
        if best:
            row += f" {fmt(best[scale]['wrist_mm'])} | {fmt(best[scale]['arm_vector_mm'])} |"
        lines.append(row)
    spread = np.array([e["oracles_mm"]["markers_mean_shoulder"] for e in sweep.values()])
    error = np.array([e["wrist_mm"]["mean"] for e in sweep.values()])
    slope, intercept = np.polyfit(spread, error, 1)
    monotonic = bool(np.all(np.diff(error) > 0))
    first, last = list(sweep)[0], list(sweep)[-1]
    lines += ["", f"From x {first} to x {last} the MLP's error goes from {error[0]:.1f} to {error[-1]:.1f} mm "
              f"({'rising at every step' if monotonic else 'not rising at every step'}); a line through the four "
              f"points gives {slope:.2f} mm of wrist error per mm of shoulder spread (intercept {intercept:.1f} mm "
              "at no spread). " + _inference_sentence(sweep)]
    if best:
        lines += ["", _best_sentence(sweep, best, spread)]
    return lines


def _best_sentence(sweep: dict, best: dict, spread: np.ndarray) -> str:
    mlp = np.array([e["wrist_mm"]["mean"] for e in sweep.values()])
    new = np.array([best[k]["wrist_mm"]["mean"] for k in sweep])
    arm = np.array([best[k]["arm_vector_mm"]["mean"] for k in sweep])
    slope = np.polyfit(spread, new, 1)[0]
    better = [f"x {k}" for k, m, n in zip(sweep, mlp, new) if n < m]
    return (f"The best model's wrist error goes from {new[0]:.1f} to {new[-1]:.1f} mm ({slope:.2f} mm per mm of "
            f"shoulder spread), below the MLP's at {', '.join(better) if better else 'no spread'}; its arm vector "
            f"stays between {arm.min():.1f} and {arm.max():.1f} mm whatever the spread, as it should: the stance "
            "moves the shoulder, not the arm.")


def _epochs_note(epochs: int) -> str:
    default = WristTrainConfig().epochs
    return "" if epochs == default else f" in place of the default {default}, to fit the run's time"


def report(results: dict) -> str:
    budget, shares, arm, sweep = results["budget"], results["shares"], results["arm_vector"], results["sweep"]
    d = budget["default"]
    fixed = budget["shoulder_fixed"]["stance"]
    body = [
        f"The paper's wrist MLP (all 18 channels, default model and training config with the reverse curriculum, "
        f"{results['epochs']} epochs{_epochs_note(results['epochs'])}; the checkpoint keeps the best validation "
        f"epoch once every frame is admitted), "
        f"{len(results['seeds'])} training seeds ({', '.join(map(str, results['seeds']))}) per condition, simulator "
        f"seed {results['simulator_seed']} in every condition ({d['episodes']['train']} train / "
        f"{d['episodes']['test']} test reaches each). Errors: mean over all test frames, mm; "
        "[95 % t-interval across seeds]. A factor's share is the default's error minus the error with that factor "
        "removed, paired by seed. Kinematics columns (no training): wrist = shoulder + l_u u + l_f f with u, f from "
        "the motion-capture markers or from the bands' true orientations through the nominal mount (donning "
        "errors remain), and the true or the training split's mean shoulder. "
        + _status_note(all_runs(results), results["epochs"]),
        "",
        "### Error budget",
        "",
        *budget_table(budget, shares),
        "",
        "Every body is p1's in the default campaign already (it has only p1), so that row would repeat the "
        "default. *Shoulder fixed*: facing only, no yaw jitter (so the turned stance's back-off has no effect), "
        "distance and lateral place at their midpoints, standing (no seat); what still moves it is the trunk's "
        f"shift and sway within each reach ({fixed['in_reach_shoulder_motion_mm']:.1f} mm on average, up to "
        f"{fixed['in_reach_shoulder_motion_max_mm']:.0f} mm) and the step back from the board when a resting hand "
        f"would be too close ({100 * fixed['stepped_back_fraction']:.1f} % of reaches, up to "
        f"{fixed['stepped_back_max_mm']:.0f} mm); the rest shoulder spreads {fixed['rest_shoulder_spread_mm']:.1f} mm "
        "about its mean.",
        "",
        "Removing one factor at a time:",
        *share_sentences(budget, shares),
        "",
        "### Oracles on the default campaign",
        "",
        "| estimate | test error (mm) |",
        "|---|---:|",
        f"| (a) kinematics: marker directions + true shoulder | {d['oracles_mm']['markers_true_shoulder']:.1f} |",
        f"| (b) kinematics: marker directions + mean shoulder | {d['oracles_mm']['markers_mean_shoulder']:.1f} |",
        f"| (c) kinematics: band orientations + true shoulder | {d['oracles_mm']['bands_true_shoulder']:.1f} |",
        f"| (d) kinematics: band orientations + mean shoulder | {d['oracles_mm']['bands_mean_shoulder']:.1f} |",
        f"| wrist MLP (wrist label) | {fmt(d['wrist_mm'])} |",
        f"| MLP on the arm-vector label (wrist - shoulder), its arm-vector error | {fmt(arm['arm_vector_mm'])} |",
        f"| that arm vector + the training mean shoulder, wrist error | {fmt(arm['wrist_with_mean_shoulder_mm'])} |",
        "",
        *oracle_sentences(budget, arm),
        "",
        "### Difficulty sweep",
        "",
        "The stance spread (shoulder distance and lateral ranges about their midpoints, the turned stance's "
        "back-off, the facing yaw's std) scaled; stance types, turned angles and the seat stay as they are. x 1 is "
        "the default campaign (the same runs as above)."
        + (" The best model: armvec trained as imureach.train.default_models trains it (in the mount's frames, "
           "every-epoch selection), the same seeds and epochs, its wrist error with its own shoulder estimate."
           if results.get("sweep_best") else " The best new model's column is added by bench_sweep_best.py."),
        "",
        *sweep_lines(sweep, results.get("sweep_best")),
        "",
        f"Run time: {results['total_seconds'] / 60:.0f} min ({results['threads']} PyTorch thread"
        f"{'s' if results['threads'] != 1 else ''}), {results['training_runs']} training runs"
        + (f"; the best model's sweep {results['sweep_best_seconds'] / 60:.0f} min more." if results.get("sweep_best")
           else "."),
    ]
    return "\n".join(body)


def measure(seeds: list[int], epochs: int, threads: int) -> dict:
    """Every training run and oracle: the figures the section is written from."""
    base = SimulatorConfig()
    started = time.perf_counter()
    budget = {c.key: run_condition(c, seeds, epochs) for c in budget_conditions(base)}
    arm = run_arm_vector(base, seeds, epochs)
    sweep = {f"{s:g}": budget["default"] if c.key == "default" else run_condition(c, seeds, epochs)
             for s, c in zip(SWEEP_SCALES, sweep_conditions(base))}
    return {
        "seeds": seeds, "epochs": epochs, "threads": threads, "simulator_seed": base.seed,
        "budget": budget, "shares": {k: share(budget["default"], v) for k, v in budget.items() if k != "default"},
        "arm_vector": arm, "sweep": sweep,
        "training_runs": len(seeds) * (len(budget) + 1 + len(sweep) - 1),
        "total_seconds": time.perf_counter() - started,
    }


def main() -> None:
    run_training_benchmark("wrist-budget", "bench_wrist_budget.py", __doc__.splitlines()[0], measure, report)


if __name__ == "__main__":
    main()
