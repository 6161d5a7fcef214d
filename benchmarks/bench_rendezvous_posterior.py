"""The robot that acts on the cell posterior against the one on LSTM-Pos, in the rendezvous study,
one run on the same reaches.

Models trained on the default campaign of p1 (seed 0): the armvec wrist model and LSTM-Pos on it as
`imureach demo` trains them (quick profile), and the cell-posterior model (raw channels and the
armvec estimates, RecurrentTrainConfig()) on that same wrist model. 200 reaches per participant,
each participant's reaches one hand-over session in order. Conditions: the shoulder prior alone (the
wrist model's own shoulder estimate); with the participant's measures (arm scale, shoulder height), the
own shoulder held through each reach (`rendezvous --measured-body --hold-shoulder`); calibrated (the
measures and self-calibration from every hand-over: `--measured-body --self-calibrate`); and each
reach's true shoulder given with the measures' arm scale (`--measured-body --shoulder-known`, standing
in for a perfect calibration). In every study the predictive robot (with the posterior model: the
commit policy of imureach.robot.commit) and the reactive robot play the same reaches. Each model's
predictive robot runs with the stopped-hand rule (the default: once the stream says the motion is
over, to the wrist estimates' mean since) and without it (`--no-stopped-hand`).

    python benchmarks/bench_rendezvous_posterior.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import write_section  # noqa: E402

NAME = "rendezvous-posterior"
REACHES = 200
PARTICIPANTS = ("p1", "p2", "p3")
CONDITIONS = {
    "shoulder prior": {},
    "measured, held": {"measured_body": True, "hold_shoulder": True},
    "calibrated": {"measured_body": True, "self_calibrate": True},
    "shoulder known": {"measured_body": True, "shoulder": "known"},
}
RULES = ("stop rule", "no stop rule")  # the commit policy's stopped_hand on (the default) and off
# the goals for the predictive robot, per condition: p1, then p2 and p3
GOALS = {"shoulder prior": (0.60, 0.55), "measured, held": (0.60, 0.55), "calibrated": (0.90, 0.85),
         "shoulder known": (0.90, 0.85)}
WAIT_RATIO_GOAL = 0.6


def _study(model: str, run: str, condition: str, folder: str) -> tuple[str, str, dict, list[dict], float]:
    """One study; ``run``: "MODEL, RULE"."""
    import torch

    from imureach.models.checkpoint import load_checkpoint
    from imureach.robot.commit import CommitConfig
    from imureach.robot.rendezvous import run_study
    from imureach.robot.study import StudyConfig

    torch.set_num_threads(1)
    started = time.perf_counter()
    commit = CommitConfig(stopped_hand=run.endswith(f", {RULES[0]}"))
    config = StudyConfig(reaches=REACHES, commit=commit, **CONDITIONS[condition])
    out = Path(folder) / f"study-{run}-{condition}".replace(" ", "-").replace(",", "")
    result = run_study(load_checkpoint(model), config, out, f"{run}, {condition}", show_trials=1, progress=False)
    trials = [t.to_dict() for t in result.trials]
    return run, condition, result.summary, trials, time.perf_counter() - started


def _train(folder: Path) -> tuple[dict[str, str], dict[str, float]]:
    """The two target checkpoints on one armvec wrist model, and the seconds each took."""
    import torch

    from imureach.models.checkpoint import load_checkpoint, save_checkpoint
    from imureach.models.posterior import PosteriorModelConfig
    from imureach.sim.config import SimulatorConfig
    from imureach.sim.simulator import simulate_dataset
    from imureach.train.default_models import target_folder, train_pair
    from imureach.train.profiles import training_profile
    from imureach.train.recurrent import RecurrentTrainConfig, train_recurrent

    torch.set_num_threads(1)
    dataset = simulate_dataset(SimulatorConfig(seed=0))
    started = time.perf_counter()
    train_pair(dataset, training_profile("quick").with_seed(0), folder / "quick", progress=False, wrist_kind="armvec")
    lstm = folder / "quick" / target_folder("armvec")
    lstm_s = time.perf_counter() - started
    started = time.perf_counter()
    posterior = train_recurrent(dataset, load_checkpoint(lstm).wrist, PosteriorModelConfig(input="raw+positions"),
                                RecurrentTrainConfig(), progress=False)
    save_checkpoint(posterior, folder / "posterior")
    return ({"LSTM-Pos": str(lstm), "posterior": str(folder / "posterior")},
            {"LSTM-Pos (with the wrist model)": lstm_s, "posterior": time.perf_counter() - started})


def _cell(entry: dict, robot: str) -> str:
    r = entry[robot]
    return f"{100 * r['success']:.1f} [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"


def _wait(entry: dict) -> str:
    paired = entry["paired_wait"]
    if not paired["n"] or paired["ratio"] is None:
        return "-"
    return (f"{paired['predictive_mean_s']:.2f} / {paired['reactive_mean_s']:.2f} = {paired['ratio']:.2f} "
            f"({paired['n']})")


def _goal_lines(summaries: dict, runs: list[str]) -> list[str]:
    lines = []
    for condition, (p1_goal, others_goal) in GOALS.items():
        for model in runs:
            entry = summaries[(model, condition)]
            rates = {p: entry[p]["predictive"]["success"] for p in PARTICIPANTS}
            met = rates["p1"] >= p1_goal and all(rates[p] >= others_goal for p in ("p2", "p3"))
            ratios = [entry[p]["paired_wait"]["ratio"] for p in PARTICIPANTS]
            waits = all(r is not None and r <= WAIT_RATIO_GOAL for r in ratios)
            lines.append(
                f"- {model}, {condition}: p1 at least {100 * p1_goal:.0f} %, p2 and p3 at least "
                f"{100 * others_goal:.0f} %: {'met' if met else 'not met'} ("
                + ", ".join(f"{p} {100 * r:.1f} %" for p, r in rates.items())
                + f"); predictive waiting at most {WAIT_RATIO_GOAL} x reactive: {'met' if waits else 'not met'} ("
                + ", ".join("-" if r is None else f"{r:.2f}" for r in ratios) + ").")
    return lines


def _limits(summaries: dict) -> list[str]:
    """What limits success, from the numbers: where the robot's hand ends against the true wrist,
    and the model's last target, per condition (the posterior model with the stop rule)."""
    lines = []
    run = f"posterior, {RULES[0]}"
    for condition in CONDITIONS:
        entry = summaries[(run, condition)]
        final = ", ".join(f"{p} {entry[p]['predictive']['final_mm_median']:.0f}" for p in PARTICIPANTS)
        reactive = ", ".join(f"{p} {entry[p]['reactive']['final_mm_median']:.0f}" for p in PARTICIPANTS)
        errors = ", ".join(f"{p} {entry[p]['predictive']['target_error_mm_median']:.0f}" for p in PARTICIPANTS)
        lines.append(f"- {condition}: the robot's hand ends {final} mm from the true wrist (median; the reactive "
                     f"robot's {reactive}), against the 60 mm success radius; the model's last target {errors} mm.")
    return lines


def _rule_gains(summaries: dict) -> list[str]:
    """The stopped-hand rule's change in predictive success, points, per model and condition."""
    lines = []
    for model in MODELS:
        for condition in CONDITIONS:
            on, off = summaries[(f"{model}, {RULES[0]}", condition)], summaries[(f"{model}, {RULES[1]}", condition)]
            gains = ", ".join(f"{p} {100 * (on[p]['predictive']['success'] - off[p]['predictive']['success']):+.1f}"
                              for p in PARTICIPANTS)
            lines.append(f"- {model}, {condition}: {gains}.")
    return lines


MODELS = ("posterior", "LSTM-Pos")


def main() -> None:
    names = [f"{m}, {r}" for m in MODELS for r in RULES]
    with tempfile.TemporaryDirectory() as folder:
        models, trained = _train(Path(folder))
        jobs = [(models[name.split(", ")[0]], name, c, folder) for name in names for c in CONDITIONS]
        with ProcessPoolExecutor(max_workers=2) as pool:
            runs = list(pool.map(_study, *zip(*jobs)))
    summaries = {(m, c): summary for m, c, summary, _, _ in runs}
    seconds = {f"{m}, {c}": s for m, c, _, _, s in runs}
    committed = {}
    for m, c, _, trials, _ in runs:
        predictive = [t for t in trials if t["robot"] == "predictive"]
        committed[f"{m}, {c}"] = sum(t["committed_cell"] is not None for t in predictive) / len(predictive)
    lines = [
        f"{REACHES} reaches per participant (seed 2000), one hand-over session each, through the streaming "
        "predictor into the planner; success of the robot's hand within 60 mm of the true wrist within 1 s after "
        "the motion ends, % [Wilson 95 % CI]; waiting time, s, predictive / reactive on the reaches where both "
        "succeed (their ratio; n). Models trained on p1's default campaign only: " + ", ".join(
            f"{k} {v:.0f} s" for k, v in trained.items()) + "; studies: " + ", ".join(
            f"{k} {v:.0f} s" for k, v in seconds.items()) + " (2 shared cores, two studies at a time). With the "
        "posterior model the predictive robot drives to the point of least expected distance and commits to a "
        "cell once it holds 80 % (share of reaches ending committed: " + ", ".join(
            f"{k} {100 * v:.0f} %" for k, v in committed.items() if k.startswith("posterior")) + "); with the stop "
        "rule, once the stream says the motion is over (flag stopped), it drives to the wrist estimates' mean "
        "since, with either model.",
        "",
        "| target model, robot | condition | participant | predictive | reactive | wait pred. / react. = ratio (n) | "
        "target error at the end, mm, median |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    for (model, condition), summary in summaries.items():
        for p in PARTICIPANTS:
            entry = summary[p]
            error = entry["predictive"]["target_error_mm_median"]
            lines.append(f"| {model} | {condition} | {p}{' (trained)' if p == 'p1' else ' (unseen)'} | "
                         f"{_cell(entry, 'predictive')} | {_cell(entry, 'reactive')} | {_wait(entry)} | "
                         f"{'-' if error is None else f'{error:.0f}'} |")
    lines += ["", "Goals (computed from the table):", *_goal_lines(summaries, names), "", "What limits it:",
              *_limits(summaries), "", "The stop rule's change in predictive success (points, on against off):",
              *_rule_gains(summaries)]
    figures = {"reaches": REACHES, "trained_s": trained, "seconds": seconds, "committed_share": committed,
               "summaries": {f"{m}, {c}": s for (m, c), s in summaries.items()}}
    write_section(NAME, "python benchmarks/bench_rendezvous_posterior.py", "\n".join(lines), figures)


if __name__ == "__main__":
    main()
