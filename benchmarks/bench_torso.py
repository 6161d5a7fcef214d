"""The torso band in the armvec wrist model: with and without torso inputs, and the stance term.

The default campaign simulated with the sternum band
(SimulatorConfig(torso=TorsoConfig(enabled=True)), 840 / 336 reaches; the arm's readings, markers
and targets are those of the same campaign without it, checked here), and the error budget's
shoulder-fixed campaign (benchmarks/bench_wrist_budget.py: facing only, no yaw jitter, distance and
lateral place at their midpoints) with the band too. On each, per training seed, the armvec model
without and with torso inputs (the torso band's readings and a presence flag, read by the shoulder
head), trained as the quick profile trains the best wrist model (8 epochs, in the mount's frames,
the sternum band turned in training, every-epoch selection). Reports on the test split: wrist error
(the model's own shoulder), arm-vector error and shoulder-estimate error; the torso model without
its torso (its two-band path); the shoulder estimate by stance and by axis; the stance term, the
default campaign's wrist error minus the shoulder-fixed campaign's, paired by seed, and its ratio
with the torso over without; shoulder oracles from the torso's true heading; and, on the first seed,
the torso model without turning the torso band in training (torso_mount_deg=0).

    python benchmarks/bench_torso.py [--seeds 3] [--epochs 8] [--threads 1] [--print-only]
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import run_training_benchmark  # noqa: E402
from bench_wrist_budget import fixed_shoulder, interval  # noqa: E402

from imureach.data.dataset import Dataset  # noqa: E402
from imureach.eval.evaluate import evaluate_checkpoint  # noqa: E402
from imureach.eval.metrics import errors_mm  # noqa: E402
from imureach.models.armvec import ArmVecModelConfig  # noqa: E402
from imureach.models.inference import predict_separated  # noqa: E402
from imureach.sim.config import SimulatorConfig, TorsoConfig  # noqa: E402
from imureach.sim.simulator import run_simulation, to_dataset  # noqa: E402
from imureach.train.armvec import train_armvec  # noqa: E402
from imureach.train.data import episode_arrays  # noqa: E402
from imureach.train.default_models import BEST_MOUNT_FRAME, best_wrist_training  # noqa: E402
from imureach.train.profiles import QUICK  # noqa: E402

SHOULDER = ("shoulder_x", "shoulder_y", "shoulder_z")
STANCES = ("facing", "turned", "sitting")
GOAL_RATIO = 0.6  # the stance term with the torso band at most this share of its value without


def campaigns() -> tuple[dict[str, tuple[Dataset, np.ndarray]], dict[str, float]]:
    """The default and the shoulder-fixed campaigns with the torso band: each dataset and its test
    reaches' stances, and the default campaign's shoulder oracles; refuses to go on if the band
    changed the arm's readings."""
    base = SimulatorConfig(torso=TorsoConfig(enabled=True))
    out, oracles = {}, {}
    for key, config in (("default", base), ("shoulder_fixed", dataclasses.replace(base, stance=fixed_shoulder(
            base.stance)))):
        sim = run_simulation(config)
        dataset = to_dataset(sim)
        out[key] = (dataset, sim.torso.stance[dataset.episodes("test").episode_index])
        if key == "default":
            oracles = shoulder_oracles(sim, dataset)
    two_band = to_dataset(run_simulation(SimulatorConfig()))
    if not np.array_equal(two_band.imu(), out["default"][0].imu()):
        raise SystemExit("the torso band changed the arm's readings: the comparison would not be of the same reaches")
    return out, oracles


def shoulder_oracles(sim, dataset: Dataset) -> dict[str, float]:
    """Test shoulder errors (mean mm over frames) of one place per reach, no training of a network:
    the training mean; a least-squares fit on the training reaches from the torso's true heading at
    rest (what a perfect torso band tells of the stance); from the heading and whether the person
    sits; and each reach's own mean shoulder (the stance known exactly, the motion within the reach not)."""
    forward = sim.torso.rest[:, :, 2]  # the torso's forward axis in the board frame
    yaw = np.arctan2(-forward[:, 0], forward[:, 1])
    sitting = (sim.torso.stance == "sitting").astype(float)
    basis = np.stack([np.ones_like(yaw), np.sin(yaw), np.cos(yaw), np.sin(2 * yaw), np.cos(2 * yaw)], axis=1)
    index = {split: dataset.episodes(split).episode_index for split in ("train", "test")}
    shoulder = {split: dataset.frames(SHOULDER, split).astype(np.float64) for split in index}
    truth = shoulder["test"]

    def fitted(features: np.ndarray) -> float:
        weights, *_ = np.linalg.lstsq(features[index["train"]], shoulder["train"].mean(axis=1), rcond=None)
        return float(errors_mm((features[index["test"]] @ weights)[:, None, :], truth).mean())

    mean = shoulder["train"].reshape(-1, 3).mean(axis=0)
    return {"mean_mm": float(errors_mm(np.broadcast_to(mean, truth.shape), truth).mean()),
            "heading_mm": fitted(basis), "heading_sitting_mm": fitted(np.column_stack([basis, sitting])),
            "own_reach_mean_mm": float(errors_mm(truth.mean(axis=1, keepdims=True), truth).mean())}


def training(seed: int, epochs: int):
    return dataclasses.replace(best_wrist_training(QUICK.wrist), seed=seed, epochs=epochs)


def shoulder_detail(checkpoint, dataset: Dataset, stances: np.ndarray, torso: bool = True) -> dict:
    """The shoulder estimate's test error (mean mm over frames) by stance, and its mean absolute
    error per axis (x along the board, y towards it, z up), mm."""
    test = episode_arrays(dataset, "test")
    own, arm = predict_separated(checkpoint, test.imu, body=test.body_m, torso=test.torso if torso else None,
                                 session=test.donnings)
    truth = dataset.frames(SHOULDER, "test")
    error = errors_mm(own - arm, truth)
    by_stance = {s: float(error[stances == s].mean()) for s in STANCES if np.any(stances == s)}
    axes = 1000.0 * np.abs(own - arm - truth).reshape(-1, 3).mean(axis=0)
    return {"by_stance_mm": by_stance, "by_axis_mm": dict(zip("xyz", map(float, axes))),
            "wrist_mm": float(errors_mm(own, test.wrist).mean())}


def fit(dataset: Dataset, stances: np.ndarray, config: ArmVecModelConfig, seed: int, epochs: int) -> dict:
    started = time.perf_counter()
    checkpoint = train_armvec(dataset, config, training(seed, epochs), progress=False)
    seconds = time.perf_counter() - started
    result = evaluate_checkpoint(checkpoint, dataset)
    run = {"seed": seed, "wrist_mm": result.summary.mean_mm, "arm_vector_mm": result.info["arm_vector_mm"],
           "shoulder_mm": result.info["shoulder_mm"], "status": checkpoint.metrics["status"],
           "train_seconds": seconds, "shoulder": shoulder_detail(checkpoint, dataset, stances)}
    if config.torso_inputs:  # the same model where the torso is absent: its two-band path
        run["without_torso"] = shoulder_detail(checkpoint, dataset, stances, torso=False)
    return run


MODELS = {"armvec": ArmVecModelConfig(mount_frame=BEST_MOUNT_FRAME),
          "armvec_torso": ArmVecModelConfig(torso_inputs=True, mount_frame=BEST_MOUNT_FRAME)}
# the torso band never turned in training
UNTURNED = ArmVecModelConfig(torso_inputs=True, torso_mount_deg=0.0, mount_frame=BEST_MOUNT_FRAME)


def measure(seeds: list[int], epochs: int, threads: int) -> dict:
    started = time.perf_counter()
    data, oracles = campaigns()
    runs = {campaign: {model: [] for model in MODELS} for campaign in data}
    for seed in seeds:
        for campaign, (dataset, stances) in data.items():
            for model, config in MODELS.items():
                runs[campaign][model].append(fit(dataset, stances, config, seed, epochs))
                r = runs[campaign][model][-1]
                print(f"seed {seed} {campaign} {model}: wrist {r['wrist_mm']:.1f}, arm {r['arm_vector_mm']:.1f}, "
                      f"shoulder {r['shoulder_mm']:.1f} mm ({r['train_seconds']:.0f} s)", flush=True)
    unturned = {campaign: fit(dataset, stances, UNTURNED, seeds[0], epochs) for campaign, (dataset, stances)
                in data.items()}
    for campaign, r in unturned.items():
        print(f"seed {seeds[0]} {campaign} torso never turned: wrist {r['wrist_mm']:.1f}, shoulder "
              f"{r['shoulder_mm']:.1f}", flush=True)
    dataset, stances = data["default"]
    return {"seeds": seeds, "epochs": epochs, "threads": threads,
            "episodes": {split: int(n) for split, n in dataset.meta.splits.items()},
            "stance_counts": {s: int(np.sum(stances == s)) for s in STANCES},
            "runs": runs, "unturned": unturned, "summary": summarize(runs), "oracles": oracles,
            "total_seconds": time.perf_counter() - started}


def summarize(runs: dict) -> dict:
    """Intervals across seeds of every figure, the differences paired by seed, the stance terms."""
    column = lambda rs, key: interval([r[key] for r in rs])  # noqa: E731
    out = {campaign: {model: {key: column(rs, key) for key in ("wrist_mm", "arm_vector_mm", "shoulder_mm")}
                      for model, rs in models.items()} for campaign, models in runs.items()}
    default, fixed = runs["default"], runs["shoulder_fixed"]
    out["torso_gain_mm"] = {key: interval([a[key] - b[key] for a, b in zip(default["armvec"], default["armvec_torso"])])
                            for key in ("wrist_mm", "arm_vector_mm", "shoulder_mm")}
    terms = {model: [d["wrist_mm"] - f["wrist_mm"] for d, f in zip(default[model], fixed[model])] for model in MODELS}
    out["stance_term_mm"] = {model: interval(values) for model, values in terms.items()}
    out["stance_ratio"] = interval([t / n for t, n in zip(terms["armvec_torso"], terms["armvec"])])
    # against one floor for both: the plain model's error with the shoulder fixed (no stance to tell)
    floor = [d["wrist_mm"] - f["wrist_mm"] for d, f in zip(default["armvec_torso"], fixed["armvec"])]
    out["stance_term_common_floor_mm"] = interval(floor)
    out["stance_ratio_common_floor"] = interval([t / n for t, n in zip(floor, terms["armvec"])])
    out["two_band_path_wrist_mm"] = interval([r["without_torso"]["wrist_mm"] for r in default["armvec_torso"]])
    for key in ("by_stance_mm", "by_axis_mm"):
        out[key] = {model: {part: interval([r["shoulder"][key][part] for r in rs]) for part in rs[0]["shoulder"][key]}
                    for model, rs in default.items()}
    return out


# --- the report ---------------------------------------------------------------------------------


def fmt(entry: dict, digits: int = 1) -> str:
    if entry["low"] is None:
        return f"{entry['mean']:.{digits}f}"
    return f"{entry['mean']:.{digits}f} [{entry['low']:.{digits}f}, {entry['high']:.{digits}f}]"


def _verdict(ratio: dict) -> str:
    if ratio["high"] is not None and ratio["high"] <= GOAL_RATIO:
        return "met (the whole interval is at or below it)"
    if ratio["mean"] <= GOAL_RATIO:
        return "met on the mean, not by the whole interval"
    return f"not met: {ratio['mean'] - GOAL_RATIO:.2f} above it"


def _main_table(s: dict) -> list[str]:
    d, f = s["default"], s["shoulder_fixed"]
    rows = [("wrist, own shoulder estimate", "wrist_mm"), ("arm vector", "arm_vector_mm"),
            ("shoulder estimate", "shoulder_mm")]
    lines = ["| test error (mm) | armvec | armvec + torso | gain, paired by seed |", "|---|---:|---:|---:|"]
    for label, key in rows:
        lines.append(f"| {label} | {fmt(d['armvec'][key])} | {fmt(d['armvec_torso'][key])} | "
                     f"{fmt(s['torso_gain_mm'][key])} |")
    lines.append(f"| wrist, the torso model without its torso (two-band path) | | "
                 f"{fmt(s['two_band_path_wrist_mm'])} | |")
    lines.append(f"| wrist, shoulder-fixed campaign | {fmt(f['armvec']['wrist_mm'])} | "
                 f"{fmt(f['armvec_torso']['wrist_mm'])} | |")
    lines.append(f"| **stance term** (default - shoulder fixed) | {fmt(s['stance_term_mm']['armvec'])} | "
                 f"{fmt(s['stance_term_mm']['armvec_torso'])} | |")
    return lines


def _detail_table(s: dict, counts: dict) -> list[str]:
    lines = ["| shoulder estimate, test (mm) | armvec | armvec + torso |", "|---|---:|---:|"]
    for stance, entry in s["by_stance_mm"]["armvec"].items():
        lines.append(f"| {stance} ({counts[stance]} reaches), mean distance | {fmt(entry)} | "
                     f"{fmt(s['by_stance_mm']['armvec_torso'][stance])} |")
    names = {"x": "x, along the board", "y": "y, towards the board", "z": "z, height"}
    for axis, entry in s["by_axis_mm"]["armvec"].items():
        lines.append(f"| {names[axis]}, mean absolute | {fmt(entry)} | {fmt(s['by_axis_mm']['armvec_torso'][axis])} |")
    return lines


def _unturned_table(results: dict) -> list[str]:
    seed = results["seeds"][0]
    lines = [f"| seed {seed}, test (mm) | armvec | armvec + torso | armvec + torso, the band never turned in "
             "training |", "|---|---:|---:|---:|"]
    for campaign, label in (("default", "default campaign"), ("shoulder_fixed", "shoulder-fixed campaign")):
        runs = results["runs"][campaign]
        for key, what in (("wrist_mm", "wrist"), ("shoulder_mm", "shoulder")):
            lines.append(f"| {label}: {what} | {runs['armvec'][0][key]:.1f} | {runs['armvec_torso'][0][key]:.1f} | "
                         f"{results['unturned'][campaign][key]:.1f} |")
    return lines


def _remains(results: dict) -> str:
    s, o = results["summary"], results["oracles"]
    stance = s["by_stance_mm"]
    drop = {k: stance["armvec"][k]["mean"] - stance["armvec_torso"][k]["mean"] for k in stance["armvec"]}
    axes = s["by_axis_mm"]
    kept = ", ".join(f"{a} {axes['armvec_torso'][a]['mean']:.1f} mm (from {axes['armvec'][a]['mean']:.1f})"
                     for a in "xyz")
    torso = s["default"]["armvec_torso"]["shoulder_mm"]["mean"]
    return (
        "The torso band tells how the body is turned and leaning, not where it stands. The shoulder estimate "
        "gains by stance: " + ", ".join(f"{k} {v:.1f} mm" for k, v in drop.items()) + f"; per axis it errs by "
        f"{kept}. What a perfect torso band could tell, one shoulder place per reach fitted from the torso's true "
        f"heading at rest (least squares on the training reaches, no network), errs by {o['heading_mm']:.1f} mm "
        f"(the training mean {o['mean_mm']:.1f} mm), against {torso:.1f} mm for the torso model's head: "
        + (f"all the heading tells, and {o['heading_mm'] - torso:.1f} mm more with the arm's pose beside it. "
           if torso <= o["heading_mm"] else f"within {torso - o['heading_mm']:.1f} mm of what the heading tells. ")
        + "Knowing also whether the person sits would give "
        f"{o['heading_sitting_mm']:.1f} mm, and each reach's own mean shoulder (the stance known exactly) "
        f"{o['own_reach_mean_mm']:.1f} mm. So what remains is where the person stands: the seat (a seated "
        "shoulder is about 9 cm lower, and the trunk sits as upright as it stands), the distance from the board "
        "(0.30 to 0.36 m) and the place along it (+/- 5 cm), drawn independently of the heading, none of which "
        "turns or tilts the trunk. The heading gives the turned stance's step towards the board's end and the "
        "facing stance's turn (the shoulder swings with the trunk's yaw); the trunk's lean during the reach, a few "
        "degrees, is not told apart from the upright posture's own few degrees by one sample.")


def report(results: dict) -> str:
    s = results["summary"]
    ratio = s["stance_ratio"]
    runs = [r for c in results["runs"].values() for rs in c.values() for r in rs] + list(results["unturned"].values())
    incomplete = sum(r["status"] != "complete" for r in runs)
    return "\n".join([
        "The armvec model (3 x 512, shoulder head 2 x 256) without and with torso inputs (the torso band's 9 "
        "readings and a presence flag, read by the shoulder head; in its training 20 % of samples shown without "
        "the torso, and the band turned as if put on otherwise, 4 deg about each axis), "
        f"trained as the quick profile trains the best wrist model ({results['epochs']} epochs, mounting "
        "augmentation, every-epoch selection), "
        f"{len(results['seeds'])} training seeds ({', '.join(map(str, results['seeds']))}), on the default campaign "
        f"simulated with the torso band ({results['episodes']['train']} train / {results['episodes']['test']} test "
        "reaches; the arm's readings are those of the campaign without it, checked) and on the error budget's "
        "shoulder-fixed campaign with the band. Test errors: mean over all frames, mm [95 % t-interval across "
        "seeds]; gains and stance terms paired by seed. "
        + ("All runs completed the curriculum." if not incomplete else
           f"{incomplete} of {len(runs)} runs did not complete the curriculum."),
        "",
        *_main_table(s),
        "",
        f"The stance term with the torso band over the stance term without, per seed: {fmt(ratio, 2)}. The "
        f"acceptance is at most {GOAL_RATIO:g}: {_verdict(ratio)}. Measured against one floor for both, the "
        "model without the torso on the shoulder-fixed campaign (where there is no stance to tell), the torso "
        f"model's stance term is {fmt(s['stance_term_common_floor_mm'])} mm, a ratio of "
        f"{fmt(s['stance_ratio_common_floor'], 2)}.",
        "",
        *_detail_table(s, results["stance_counts"]),
        "",
        _remains(results),
        "",
        "Turning the torso band in training (its mounting augmentation) keeps the shoulder head from learning "
        "each session's strap: the same model on the first seed without it:",
        "",
        *_unturned_table(results),
        "",
        f"Total time {results['total_seconds'] / 60:.0f} min ({results['threads']} PyTorch thread"
        f"{'s' if results['threads'] != 1 else ''}).",
    ])


def main() -> None:
    run_training_benchmark("torso", "bench_torso.py", __doc__.splitlines()[0], measure, report)


if __name__ == "__main__":
    main()
