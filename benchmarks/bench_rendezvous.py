"""The rendezvous study at 200 reaches per participant: success within 60 mm (Wilson 95 % CI)
and waiting time, predictive robot against reactive, beside the paper's figures.

Models trained here on the default p1 campaign (seed 0): as the demo trains them (quick) and with
the full profile's training, each as LSTM-Pos on the paper's wrist MLP and on the armvec wrist
model (imureach.train.default_models: in the mount's frames, every-epoch selection), all in one
run on the same reaches. Writes its section of docs/benchmarks.md.
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import write_section  # noqa: E402

from imureach.models.checkpoint import load_checkpoint  # noqa: E402
from imureach.robot.rendezvous import run_study  # noqa: E402
from imureach.robot.study import StudyConfig  # noqa: E402
from imureach.train.default_models import train_default_models  # noqa: E402

REACHES = 200


def _row(models: str, name: str, entry: dict) -> str:
    predictive, reactive, paired = entry["predictive"], entry["reactive"], entry["paired_wait"]

    def pct(robot: dict) -> str:
        return f"{100 * robot['success']:.1f} % [{100 * robot['ci95'][0]:.1f}, {100 * robot['ci95'][1]:.1f}]"

    ratio = "-" if paired["ratio"] is None else f"{paired['ratio']:.2f}"
    waits = ("-" if not paired["n"] else
             f"{paired['predictive_mean_s']:.2f} / {paired['reactive_mean_s']:.2f} ({paired['n']})")
    median = predictive["target_error_mm_median"]
    return (f"| {models} | {name} ({'trained' if entry['in_training'] else 'unseen'}) "
            f"| {pct(predictive)} | {pct(reactive)} | "
            f"{100 * entry['paper_success']:.1f} % | {waits} | {ratio} | {predictive['final_mm_median']:.0f} / "
            f"{reactive['final_mm_median']:.0f} | {'-' if median is None else f'{median:.0f}'} |")


# (named training profile of imureach.train.profiles, wrist kind of imureach.train.default_models)
MODELS = (("quick", "wrist"), ("quick", "armvec"), ("full", "wrist"), ("full", "armvec"))


def main() -> None:
    config = StudyConfig(reaches=REACHES)
    results, times = {}, {}
    with tempfile.TemporaryDirectory() as folder:
        for profile, wrist_kind in MODELS:
            started = time.perf_counter()
            model = load_checkpoint(train_default_models(Path(folder) / profile, profile, wrist_kind=wrist_kind))
            trained = time.perf_counter() - started
            for shoulder in ("estimate", "known") if wrist_kind == "armvec" else ("estimate",):
                name = f"{profile}, {'paper MLP' if wrist_kind == 'wrist' else wrist_kind}" + (
                    ", shoulder known" if shoulder == "known" else "")
                started = time.perf_counter()
                study = dataclasses.replace(config, shoulder=shoulder)
                results[name] = run_study(model, study, Path(folder) / f"study-{len(results)}", name, progress=False)
                times[name] = (trained, time.perf_counter() - started)
                print(name, *results[name].table, sep="\n", flush=True)
    goals = {"p1": 0.95, "p2": 0.90, "p3": 0.90}
    lines = [
        f"{REACHES} simulated reaches per participant (seed {config.seed}; session {config.session!r}: "
        + ("one hand-over session per participant, in order, a stance kept for 4-12 reaches" if config.session ==
           "handover" else "reaches picked at random from three donnings, a new stance every reach")
        + "), at 60 Hz in simulated time, through the "
        "streaming predictor (PyTorch) into the planner. Models trained on the default campaign of p1 only: `quick` "
        "as `imureach demo` trains them, `full` with the full profile's training (`imureach reproduce --profile "
        "full`); LSTM-Pos on the paper's wrist MLP or on the armvec wrist model, the latter with its own shoulder "
        "estimate and with each reach's true shoulder given (*shoulder known*: `imureach rendezvous --shoulder-known`, "
        "standing in for a calibration). Speed scale "
        f"{config.planner.speed_scale:g}, hand-over offset {1000 * config.planner.handover_offset_m:.0f} mm. Success: "
        f"the robot's hand within {config.success_mm:g} mm of the true wrist within {config.window_s:g} s after the "
        "person's motion ends. "
        + "; ".join(f"{p}: training {t:.0f} s, study {s:.0f} s for {3 * REACHES} reaches and both robots"
                    for p, (t, s) in times.items()) + " (2 shared cores).",
        "",
        "| models | participant | predictive (95 % CI) | reactive (95 % CI) | paper | wait predictive / reactive, s "
        "(reaches where both succeed) | wait ratio | distance at window end, mm, median (pred. / react.) | target "
        "error at the end, mm, median |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
        *(_row(p, name, entry) for p, result in results.items() for name, entry in result.summary.items()),
        "",
    ]
    without = [n for n in results if "shoulder known" not in n]  # the goals are for models on their own
    best_name = max(without, key=lambda n: sum(e["predictive"]["success"] for e in results[n].summary.values()))
    best = results[best_name]
    lines.append(f"Goals (the best models on their own, {best_name}):")
    for name, entry in best.summary.items():
        rate = entry["predictive"]["success"]
        lines.append(f"- {name}: success at least {100 * goals[name]:.0f} %: "
                     f"{'met' if rate >= goals[name] else 'not met'} ({100 * rate:.1f} %).")
    ratios = [e["paired_wait"]["ratio"] for e in best.summary.values() if e["paired_wait"]["ratio"] is not None]
    if ratios:
        lines.append(f"- waiting time below the reactive robot's: predictive / reactive "
                     f"{', '.join(f'{r:.2f}' for r in ratios)} (p1, p2, p3).")
    figures = {"reaches": REACHES, "seed": config.seed, "by_models": {p: r.summary for p, r in results.items()},
               "seconds": {p: {"training": t, "study": s} for p, (t, s) in times.items()}}
    write_section("rendezvous", "python benchmarks/bench_rendezvous.py", "\n".join(lines), figures)


if __name__ == "__main__":
    main()
