"""The armvec wrist model beside the paper's wrist MLP on the default campaign.

The armvec model is trained three times: reading the bands in the nominal mount's frames (the best
model, imureach.features.mount: the device's errors fitted on the training split, each donning's
mount from its poses at rest), and reading them as they come, with and without mounting
augmentation (imureach.train.augment, the donning model's rotations); otherwise all are trained the
same way (default model sizes, WristTrainConfig with the reverse curriculum, the same validation
session; each selects its epoch
on its own label's validation error over every epoch, the fair rule) from the same training seeds
on one simulated campaign (SimulatorConfig(), 840 / 336 reaches). Reports, on the test split: the
MLP's wrist error; the armvec model's wrist error with its own shoulder estimate (its shoulder
head), with the training split's mean shoulder instead, its shoulder estimate's error, its
arm-vector error and its wrist error with the true shoulder given (standing in for calibration);
the differences paired by seed; the arm's kinematics with the bands' true orientations and the
true shoulder (no training: what perfect orientation estimates through the nominal mount would
give), and the goals checked against the numbers.

    python benchmarks/bench_armvec.py [--seeds 3] [--epochs N] [--threads 1] [--print-only]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import run_training_benchmark  # noqa: E402
from bench_wrist_budget import interval, oracles  # noqa: E402

from imureach.eval.evaluate import evaluate_checkpoint  # noqa: E402
from imureach.eval.metrics import errors_mm  # noqa: E402
from imureach.models.armvec import ArmVecModelConfig  # noqa: E402
from imureach.models.inference import predict_separated  # noqa: E402
from imureach.models.wrist import WristModelConfig  # noqa: E402
from imureach.sim.config import SimulatorConfig  # noqa: E402
from imureach.sim.simulator import run_simulation, to_dataset  # noqa: E402
from imureach.train.armvec import train_armvec  # noqa: E402
from imureach.train.augment import MountAugmentConfig  # noqa: E402
from imureach.train.data import episode_arrays  # noqa: E402
from imureach.train.wrist import WristTrainConfig, train_wrist  # noqa: E402

SELECTION = "every_epoch"  # the fair rule: both models keep their best held-out epoch, curriculum or not
GOAL_ARM_MM, GOAL_TRUE_SHOULDER_MM = 30.0, 35.0  # the goals for a model that keeps the shoulder apart


def mount_fit_deg(simulation, dataset) -> dict:
    """Mean angle (deg) between each test donning's fitted axes (the elbow's hinge in the upper-arm
    band's frame, the forearm in the wrist band's) and the simulator's true ones, and the nominal
    mount's, over the test donnings."""
    import numpy as np

    from imureach.features.device import fit_device
    from imureach.features.mount import NOMINAL_FOREARM, NOMINAL_HINGE, session_frames

    train, test = episode_arrays(dataset, "train"), episode_arrays(dataset, "test")
    _, mounts = session_frames(test.imu, test.session, fit_device(train.imu))
    rows = np.flatnonzero(dataset.episodes(None).split == "test")
    fitted, nominal = [], []
    for session, mount in mounts.items():
        first = rows[np.flatnonzero(test.session == session)[0]]
        hinge = simulation.mounts["upper_arm"].rotation[first].T @ [0.0, 0.0, 1.0]
        forearm = simulation.mounts["wrist"].rotation[first].T @ [1.0, 0.0, 0.0]
        angle = lambda a, b: float(np.degrees(np.arccos(np.clip(abs(a @ b), -1.0, 1.0))))  # noqa: E731
        fitted.append((angle(mount.hinge, hinge), angle(mount.forearm, forearm)))
        nominal.append((angle(NOMINAL_HINGE, hinge), angle(NOMINAL_FOREARM, forearm)))
    mean = lambda pairs, k: float(np.mean([p[k] for p in pairs]))  # noqa: E731
    return {"donnings": len(mounts), "hinge_deg": mean(fitted, 0), "forearm_deg": mean(fitted, 1),
            "nominal_hinge_deg": mean(nominal, 0), "nominal_forearm_deg": mean(nominal, 1)}


def _fit(train, config, dataset, seed: int, epochs: int, augment: bool = False) -> dict:
    started = time.perf_counter()
    train_config = WristTrainConfig(seed=seed, epochs=epochs, selection=SELECTION,
                                    mount_augment=MountAugmentConfig(enabled=augment))
    checkpoint = train(dataset, config, train_config, progress=False)
    seconds = time.perf_counter() - started
    result = evaluate_checkpoint(checkpoint, dataset)
    extra = {}
    if "arm_vector_mm" in result.info:  # the same checkpoint with the training split's mean shoulder
        test = episode_arrays(dataset, "test")
        mean_shoulder = checkpoint.model.shoulder_mean.numpy()
        wrist, _ = predict_separated(checkpoint, test.imu, mean_shoulder, session=test.donnings)
        extra = {"wrist_mean_shoulder_mm": float(errors_mm(wrist, test.wrist).mean()),
                 "shoulder_mm": result.info["shoulder_mm"]}
    best = min(
        (h for h in checkpoint.history if h["val_mm"] == checkpoint.metrics["val_mm"]),
        key=lambda h: h["epoch"],
        default=None,
    )
    return {
        "seed": seed,
        "test_mm": result.summary.mean_mm,
        "status": checkpoint.metrics["status"],
        "val_mm": checkpoint.metrics["val_mm"],
        "best_epoch": best and best["epoch"],
        "train_mm_at_best": best and best["train_mm"],
        "train_seconds": seconds,
        **{k: result.info[k] for k in ("arm_vector_mm", "wrist_true_shoulder_mm") if k in result.info},
        **extra,
    }


def measure(seeds: list[int], epochs: int, threads: int) -> dict:
    started = time.perf_counter()
    config = SimulatorConfig()
    simulation = run_simulation(config)
    dataset = to_dataset(simulation)
    mlp, plain, raw, armvec = [], [], [], []
    for seed in seeds:
        mlp.append(_fit(train_wrist, WristModelConfig(), dataset, seed, epochs))
        plain.append(_fit(train_armvec, ArmVecModelConfig(), dataset, seed, epochs))
        raw.append(_fit(train_armvec, ArmVecModelConfig(), dataset, seed, epochs, augment=True))
        armvec.append(_fit(train_armvec, ArmVecModelConfig(mount_frame=True), dataset, seed, epochs))
        for name, runs in (("without mounting augmentation", plain), ("with it", raw)):
            print(f"seed {seed}: armvec on the bands as they come, {name}: own shoulder {runs[-1]['test_mm']:.1f}, "
                  f"arm {runs[-1]['arm_vector_mm']:.1f} mm", flush=True)
        print(
            f"seed {seed}: MLP {mlp[-1]['test_mm']:.1f} mm; armvec: own shoulder {armvec[-1]['test_mm']:.1f}, "
            f"mean shoulder {armvec[-1]['wrist_mean_shoulder_mm']:.1f}, shoulder {armvec[-1]['shoulder_mm']:.1f}, arm "
            f"{armvec[-1]['arm_vector_mm']:.1f}, true shoulder {armvec[-1]['wrist_true_shoulder_mm']:.1f} mm "
            f"({mlp[-1]['train_seconds']:.0f} + {armvec[-1]['train_seconds']:.0f} s)",
            flush=True,
        )
    column = lambda runs, key: interval([r[key] for r in runs])  # noqa: E731
    return {
        "seeds": seeds,
        "epochs": epochs,
        "threads": threads,
        "simulator_seed": config.seed,
        "episodes": {split: int(n) for split, n in dataset.meta.splits.items()},
        "mlp": {"runs": mlp, "wrist_mm": column(mlp, "test_mm")},
        "armvec": {
            "runs": armvec,
            "wrist_own_shoulder_mm": column(armvec, "test_mm"),
            "wrist_mean_shoulder_mm": column(armvec, "wrist_mean_shoulder_mm"),
            "shoulder_mm": column(armvec, "shoulder_mm"),
            "arm_vector_mm": column(armvec, "arm_vector_mm"),
            "wrist_true_shoulder_mm": column(armvec, "wrist_true_shoulder_mm"),
            "train_mm_at_best": column(armvec, "train_mm_at_best"),
        },
        "armvec_plain": _as_they_come(plain),
        "armvec_raw": _as_they_come(raw),
        "own_minus_mlp_mm": interval([a["test_mm"] - m["test_mm"] for a, m in zip(armvec, mlp)]),
        "augment_arm_gain_mm": interval([p["arm_vector_mm"] - a["arm_vector_mm"] for a, p in zip(raw, plain)]),
        "mount_arm_gain_mm": interval([r["arm_vector_mm"] - a["arm_vector_mm"] for a, r in zip(armvec, raw)]),
        "mount_own_gain_mm": interval([r["test_mm"] - a["test_mm"] for a, r in zip(armvec, raw)]),
        "mount_fit": mount_fit_deg(simulation, dataset),
        "oracles_mm": oracles(dataset),
        "total_seconds": time.perf_counter() - started,
    }


def _as_they_come(runs: list[dict]) -> dict:
    column = lambda key: interval([r[key] for r in runs])  # noqa: E731
    return {"runs": runs, "wrist_own_shoulder_mm": column("test_mm"), "arm_vector_mm": column("arm_vector_mm"),
            "train_mm_at_best": column("train_mm_at_best")}


# --- the report ---------------------------------------------------------------------------------


def fmt(entry: dict) -> str:
    if entry["low"] is None:
        return f"{entry['mean']:.1f}"
    return f"{entry['mean']:.1f} [{entry['low']:.1f}, {entry['high']:.1f}]"


def _goal(entry: dict, goal: float, what: str) -> str:
    if entry["high"] is not None and entry["high"] <= goal:
        verdict = "met (the whole interval is at or below it)"
    elif entry["mean"] <= goal:
        verdict = "met on the mean, not by the whole interval"
    else:
        verdict = f"not met: {entry['mean'] - goal:.1f} mm above it"
    return f"- {what} at most {goal:g} mm: {fmt(entry)} mm, {verdict}."


def _prior_sentence(difference: dict, mlp: float) -> str:
    if difference["low"] is not None and difference["high"] < 0:
        verdict = "better than"
    elif difference["low"] is not None and difference["low"] > 0:
        verdict = "worse than"
    else:
        verdict = "not distinguishable from (the interval includes 0)"
    return (
        "- With its own shoulder estimate alone, wrist error no worse than the paper's MLP: the difference, "
        f"paired by seed, is {fmt(difference)} mm on the MLP's {mlp:.1f} mm, so the armvec model is "
        f"{verdict} it." + (_why_worse() if verdict == "worse than" else "")
    )


def _why_worse() -> str:
    return (" The paper's MLP, trained on the wrist, takes the shoulder's place from the arm's signals "
            "and the arm vector together, in one map; the armvec model's two heads are fitted and selected "
            "apart, so what one sample tells of both at once is lost.")


def _limits(results: dict) -> str:
    arm, oracle = results["armvec"], results["oracles_mm"]["bands_true_shoulder"]
    train_mm, arm_mm = arm["train_mm_at_best"]["mean"], arm["arm_vector_mm"]["mean"]
    if arm_mm <= GOAL_ARM_MM:
        return f"The arm vector reaches the goal ({arm_mm:.1f} mm against {GOAL_ARM_MM:g} mm)."
    return (
        f"What limits the arm vector: at its selected epoch the model errs by {train_mm:.1f} mm on its "
        f"training sessions against {arm_mm:.1f} mm on the test sessions, so it fits sessions it has seen "
        f"{arm_mm / train_mm:.1f} times better than new ones (each session puts the bands on differently); "
        "and the arm's kinematics from the bands' true orientations through the nominal mount, with the true "
        f"shoulder and the true arm lengths, already err by {oracle:.1f} mm with no training, "
        f"{_relation(oracle - GOAL_ARM_MM)} the goal: what the donning tilt costs where the mount is "
        "assumed. A model of one sample cannot tell a band's tilt on the arm from the arm's own pose, so below "
        "that floor lies only an estimate of each session's mount (a calibration, or the elbow's hinge seen "
        "over many samples), not a better model of one sample."
    )


def _augment_sentence(results: dict) -> str:
    gain, plain = results["augment_arm_gain_mm"], results["armvec_plain"]
    excludes = gain["low"] is not None and (gain["low"] > 0 or gain["high"] < 0)
    verdict = ("lowers" if gain["mean"] > 0 else "raises") if excludes else "does not distinguishably change"
    return (f"Mounting augmentation {verdict} the arm-vector error: by {fmt(gain)} mm (paired by seed) from "
            f"{plain['arm_vector_mm']['mean']:.1f} mm; without it the model errs by "
            f"{plain['train_mm_at_best']['mean']:.1f} mm on its training sessions at its selected epoch, with it by "
            f"{results['armvec_raw']['train_mm_at_best']['mean']:.1f} mm.")


def _mount_sentence(results: dict) -> str:
    gain, own, fit = results["mount_arm_gain_mm"], results["mount_own_gain_mm"], results["mount_fit"]
    excludes = gain["low"] is not None and (gain["low"] > 0 or gain["high"] < 0)
    verdict = ("lowers" if gain["mean"] > 0 else "raises") if excludes else "does not distinguishably change"
    return (f"Reading the bands in the mount's frames {verdict} the arm-vector error against the bands as they come "
            f"(with mounting augmentation): by {fmt(gain)} mm (paired by seed) from "
            f"{results['armvec_raw']['arm_vector_mm']['mean']:.1f} mm, and the wrist error with its own shoulder by "
            f"{fmt(own)} mm. The fitted mounts of the {fit['donnings']} test donnings are off the simulator's true "
            f"ones by {fit['hinge_deg']:.2f} deg (the hinge in the upper-arm band's frame) and "
            f"{fit['forearm_deg']:.2f} deg (the forearm in the wrist band's) on average, the nominal mount by "
            f"{fit['nominal_hinge_deg']:.1f} and "
            f"{fit['nominal_forearm_deg']:.1f} deg.")


def _relation(difference: float) -> str:
    return f"{abs(difference):.1f} mm {'above' if difference > 0 else 'below'}"


def report(results: dict) -> str:
    mlp, arm = results["mlp"], results["armvec"]
    rows = [
        ("paper's wrist MLP: wrist", mlp["wrist_mm"]),
        ("armvec, bands as they come, no mounting augmentation: wrist, its own shoulder estimate",
         results["armvec_plain"]["wrist_own_shoulder_mm"]),
        ("armvec, bands as they come, no mounting augmentation: arm vector", results["armvec_plain"]["arm_vector_mm"]),
        ("armvec, bands as they come, mounting augmentation: wrist, its own shoulder estimate",
         results["armvec_raw"]["wrist_own_shoulder_mm"]),
        ("armvec, bands as they come, mounting augmentation: arm vector", results["armvec_raw"]["arm_vector_mm"]),
        ("armvec: wrist, its own shoulder estimate", arm["wrist_own_shoulder_mm"]),
        ("armvec: wrist, the training split's mean shoulder", arm["wrist_mean_shoulder_mm"]),
        ("armvec: shoulder estimate", arm["shoulder_mm"]),
        ("armvec: arm vector (wrist - shoulder)", arm["arm_vector_mm"]),
        ("armvec: wrist, true shoulder given (calibration's stand-in)", arm["wrist_true_shoulder_mm"]),
    ]
    incomplete = sum(r["status"] != "complete" for r in mlp["runs"] + arm["runs"])
    runs = len(mlp["runs"]) + len(arm["runs"])
    return "\n".join(
        [
            "Every model (the paper's MLP; armvec in the mount's frames, the best model, written `armvec` below; "
            "armvec on the bands as they come, with and without mounting augmentation): all 18 channels, "
            "3 x 512, WristTrainConfig with the reverse curriculum, "
            f"{results['epochs']} epochs, {len(results['seeds'])} training seeds "
            f"({', '.join(map(str, results['seeds']))}), one campaign (SimulatorConfig(), simulator seed "
            f"{results['simulator_seed']}, {results['episodes']['train']} train / "
            f"{results['episodes']['test']} test reaches); each keeps its best validation epoch on its own "
            "label (the wrist, or the arm vector), over every epoch (selection 'every_epoch'); the armvec model's "
            "shoulder head is trained directly after it and keeps its best held-out epoch. Test errors: mean "
            "over all frames, mm [95 % t-interval "
            "across seeds]. "
            + (
                "All runs completed the curriculum."
                if not incomplete
                else f"{incomplete} of {runs} runs did not complete the curriculum."
            ),
            "",
            "| estimate | test error (mm) |",
            "|---|---:|",
            *[f"| {label} | {fmt(entry)} |" for label, entry in rows],
            f"| kinematics: band orientations + true shoulder (no training) | "
            f"{results['oracles_mm']['bands_true_shoulder']:.1f} |",
            "",
            "Against the goals:",
            _goal(arm["arm_vector_mm"], GOAL_ARM_MM, "Arm-vector error"),
            _goal(arm["wrist_true_shoulder_mm"], GOAL_TRUE_SHOULDER_MM, "Wrist error with the true shoulder"),
            _prior_sentence(results["own_minus_mlp_mm"], mlp["wrist_mm"]["mean"]),
            "",
            _mount_sentence(results),
            "",
            _augment_sentence(results),
            "",
            _limits(results),
            "",
            f"Total time {results['total_seconds'] / 60:.0f} min.",
        ]
    )


def main() -> None:
    run_training_benchmark("wrist-armvec", "bench_armvec.py", __doc__.splitlines()[0], measure, report)


if __name__ == "__main__":
    main()
