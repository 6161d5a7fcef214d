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
predictive robot runs with the stopped-hand rule (once the stream says the motion is over, to the
wrist estimates' mean since: `--stopped-hand always`) and without it (`--stopped-hand off`); the
default (`distribution`) is the first for the posterior model, the second for LSTM-Pos.

With ``--torso`` the same three models are trained again on the campaign with the sternum band (the
armvec model reading it and estimating the trunk's lean), and both play the four conditions with the
band worn, each with its default rule.

    python benchmarks/bench_rendezvous_posterior.py [--torso]
"""

from __future__ import annotations

import argparse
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
# the commit policy's stopped_hand for each rule, and each model's default (CommitConfig's "distribution")
RULES = {"stop rule": "always", "no stop rule": "off"}
DEFAULT_RULE = {"posterior": "stop rule", "LSTM-Pos": "no stop rule"}
MODELS = ("posterior", "LSTM-Pos")
TORSO = "torso band, "  # the conditions with the sternum band worn
# the goals for the predictive robot, per condition: p1, then p2 and p3
GOALS = {"shoulder prior": (0.60, 0.55), "measured, held": (0.60, 0.55), "calibrated": (0.90, 0.85),
         "shoulder known": (0.90, 0.85)}
WAIT_RATIO_GOAL = 0.6
AFTER_HANDOVERS = 10  # issue 16: success after this many hand-overs of the session


def _study(model: str, run: str, condition: str, folder: str) -> tuple[str, str, dict, list[dict], float]:
    """One study; ``run``: "MODEL, RULE"; ``condition``: a CONDITIONS key, with TORSO before it for
    the band worn."""
    import torch

    from imureach.models.checkpoint import load_checkpoint
    from imureach.robot.commit import CommitConfig
    from imureach.robot.rendezvous import run_study
    from imureach.robot.study import StudyConfig

    torch.set_num_threads(1)
    started = time.perf_counter()
    commit = CommitConfig(stopped_hand=RULES[run.split(", ")[1]])
    torso = condition.startswith(TORSO)
    config = StudyConfig(reaches=REACHES, commit=commit, torso=torso, **CONDITIONS[condition.removeprefix(TORSO)])
    out = Path(folder) / f"study-{run}-{condition}".replace(" ", "-").replace(",", "")
    result = run_study(load_checkpoint(model), config, out, f"{run}, {condition}", show_trials=1, progress=False)
    trials = [t.to_dict() for t in result.trials]
    return run, condition, result.summary, trials, time.perf_counter() - started


def _train(folder: str, torso: bool) -> tuple[dict[str, str], dict[str, float]]:
    """The two target checkpoints on one armvec wrist model (reading the sternum band or not), and
    the seconds each took."""
    import torch

    from imureach.models.checkpoint import load_checkpoint, save_checkpoint
    from imureach.models.posterior import PosteriorModelConfig
    from imureach.sim.config import SimulatorConfig, TorsoConfig
    from imureach.sim.simulator import simulate_dataset
    from imureach.train.default_models import target_folder, train_pair
    from imureach.train.profiles import training_profile
    from imureach.train.recurrent import RecurrentTrainConfig, train_recurrent

    torch.set_num_threads(1)
    dataset = simulate_dataset(SimulatorConfig(seed=0, torso=TorsoConfig(enabled=torso)))
    band = Path(folder) / ("torso" if torso else "two")
    started = time.perf_counter()
    train_pair(dataset, training_profile("quick").with_seed(0), band, progress=False, wrist_kind="armvec",
               torso_inputs=torso)
    lstm = band / target_folder("armvec")
    lstm_s = time.perf_counter() - started
    started = time.perf_counter()
    posterior = train_recurrent(dataset, load_checkpoint(lstm).wrist, PosteriorModelConfig(input="raw+positions"),
                                RecurrentTrainConfig(), progress=False)
    paths = {"LSTM-Pos": str(lstm), "posterior": str(save_checkpoint(posterior, band / "posterior"))}
    label = " (torso band)" if torso else ""
    return paths, {f"LSTM-Pos with the wrist model{label}": lstm_s, f"posterior{label}": time.perf_counter() - started}


def _cell(entry: dict, robot: str) -> str:
    r = entry[robot]
    return f"{100 * r['success']:.1f} [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"


def _wait(entry: dict) -> str:
    paired = entry["paired_wait"]
    if not paired["n"] or paired["ratio"] is None:
        return "-"
    return (f"{paired['predictive_mean_s']:.2f} / {paired['reactive_mean_s']:.2f} = {paired['ratio']:.2f} "
            f"({paired['n']})")


def _goal_lines(summaries: dict) -> list[str]:
    lines = []
    for (run, condition), entry in summaries.items():
        p1_goal, others_goal = GOALS[condition.removeprefix(TORSO)]
        rates = {p: entry[p]["predictive"]["success"] for p in PARTICIPANTS}
        met = rates["p1"] >= p1_goal and all(rates[p] >= others_goal for p in ("p2", "p3"))
        ratios = [entry[p]["paired_wait"]["ratio"] for p in PARTICIPANTS]
        waits = all(r is not None and r <= WAIT_RATIO_GOAL for r in ratios)
        both = " **both met**" if met and waits else ""
        lines.append(
            f"- {run}, {condition}: p1 at least {100 * p1_goal:.0f} %, p2 and p3 at least "
            f"{100 * others_goal:.0f} %: {'met' if met else 'not met'} ("
            + ", ".join(f"{p} {100 * r:.1f} %" for p, r in rates.items())
            + f"); predictive waiting at most {WAIT_RATIO_GOAL} x reactive: {'met' if waits else 'not met'} ("
            + ", ".join("-" if r is None else f"{r:.2f}" for r in ratios) + ")." + both)
    return lines


def _limits(summaries: dict) -> list[str]:
    """What limits success, from the numbers: where the robot's hand ends against the true wrist,
    and the model's last target, per condition (the posterior model with the stop rule)."""
    lines = []
    for (run, condition), entry in summaries.items():
        if run != "posterior, stop rule":
            continue
        final = ", ".join(f"{p} {entry[p]['predictive']['final_mm_median']:.0f}" for p in PARTICIPANTS)
        reactive = ", ".join(f"{p} {entry[p]['reactive']['final_mm_median']:.0f}" for p in PARTICIPANTS)
        errors = ", ".join(f"{p} {entry[p]['predictive']['target_error_mm_median']:.0f}" for p in PARTICIPANTS)
        lines.append(f"- {condition}: the robot's hand ends {final} mm from the true wrist (median; the reactive "
                     f"robot's {reactive}), against the 60 mm success radius; the model's last target {errors} mm.")
    return lines


def _rule_gains(summaries: dict) -> list[str]:
    """The stopped-hand rule's change in predictive success, points, per model and condition (two bands)."""
    lines = []
    for model in MODELS:
        for condition in CONDITIONS:
            on, off = summaries[(f"{model}, stop rule", condition)], summaries[(f"{model}, no stop rule", condition)]
            gains = ", ".join(f"{p} {100 * (on[p]['predictive']['success'] - off[p]['predictive']['success']):+.1f}"
                              for p in PARTICIPANTS)
            lines.append(f"- {model}, {condition}: {gains}.")
    return lines


def _later(trials: list[dict]) -> dict:
    """Per participant, the predictive robot's successes and reaches from the second reach of each
    stance on (a hand-over in that stance seen before) and after the session's first 10 reaches."""
    out = {}
    for p in PARTICIPANTS:
        mine = [t for t in trials if t["robot"] == "predictive" and t["participant"] == p]
        second = [t["success"] for t in mine if t["in_stance"] >= 1]
        after = [t["success"] for t in mine if t["reach"] >= AFTER_HANDOVERS]
        out[p] = {"from_second": [sum(second), len(second)], "after_10": [sum(after), len(after)]}
    return out


def _rate(wins_n: list[int]) -> str:
    from imureach.robot.report import wilson

    wins, n = wins_n
    if not n:
        return "-"
    low, high = wilson(wins, n)
    return f"{100 * wins / n:.1f} [{100 * low:.0f}, {100 * high:.0f}]"


def _calibration_goals(later: dict) -> list[str]:
    """Issue 16's goals where the robot calibrates from its hand-overs: at least 90 % from the second
    hand-over of a stance for everyone, and p2 and p3 within 5 points of p1 after 10 hand-overs."""
    lines = []
    for (run, condition), entry in later.items():
        if not condition.endswith("calibrated"):
            continue
        second = {p: entry[p]["from_second"][0] / max(entry[p]["from_second"][1], 1) for p in PARTICIPANTS}
        after = {p: entry[p]["after_10"][0] / max(entry[p]["after_10"][1], 1) for p in PARTICIPANTS}
        high = all(v >= 0.9 for v in second.values())
        close = all(after[p] >= after["p1"] - 0.05 for p in ("p2", "p3"))
        lines.append(f"- {run}, {condition}: at least 90 % from the second hand-over of a stance: "
                     f"{'met' if high else 'not met'} (" + ", ".join(f"{p} {100 * v:.1f} %" for p, v in second.items())
                     + f"); p2 and p3 within 5 points of p1 after {AFTER_HANDOVERS} hand-overs: "
                     f"{'met' if close else 'not met'} (" + ", ".join(f"{p} {100 * v:.1f} %" for p, v in after.items())
                     + ").")
    return lines


def _jobs(models: dict[str, str], torso_models: dict[str, str] | None, folder: str) -> list[tuple]:
    """Every study: two bands, each model with each rule; with the band, each model with its default."""
    jobs = [(models[m], f"{m}, {r}", c, folder) for m in MODELS for r in RULES for c in CONDITIONS]
    if torso_models:
        jobs += [(torso_models[m], f"{m}, {DEFAULT_RULE[m]}", TORSO + c, folder) for m in MODELS for c in CONDITIONS]
    return jobs


def _report(runs: list[tuple], trained: dict[str, float], command: str) -> None:
    summaries = {(m, c): summary for m, c, summary, _, _ in runs}
    seconds = {f"{m}, {c}": s for m, c, _, _, s in runs}
    later = {(m, c): _later(trials) for m, c, _, trials, _ in runs}
    committed = {}
    for m, c, _, trials, _ in runs:
        predictive = [t for t in trials if t["robot"] == "predictive"]
        committed[f"{m}, {c}"] = sum(t["committed_cell"] is not None for t in predictive) / len(predictive)
    lines = [
        f"{REACHES} reaches per participant (seed 2000), one hand-over session each, through the streaming "
        "predictor into the planner; success of the robot's hand within 60 mm of the true wrist within 1 s after "
        "the motion ends, % [Wilson 95 % CI]; waiting time, s, predictive / reactive on the reaches where both "
        "succeed (their ratio; n). Models trained on p1's default campaign only (each set on its own wrist model; "
        "the two sets in parallel): " + ", ".join(f"{k} {v:.0f} s" for k, v in trained.items()) + "; studies: "
        + ", ".join(f"{k} {v:.0f} s" for k, v in seconds.items()) + " (2 shared cores, two studies at a time). "
        "With the posterior model the predictive robot drives to the point of least expected distance and commits "
        "to a cell once it holds 80 % (share of reaches ending committed: " + ", ".join(
            f"{k} {100 * v:.0f} %" for k, v in committed.items() if k.startswith("posterior")) + "). *stop rule*: "
        "once the stream says the motion is over (flag stopped), the robot drives to the wrist estimates' mean "
        "since (`--stopped-hand always`); *no stop rule*: to the model's target all through (`--stopped-hand "
        "off`). The default, `distribution`, is the stop rule for the posterior model (its predictions carry a "
        "distribution) and none for LSTM-Pos. *torso band*: the models trained with the sternum band, worn in "
        "the study.",
        "",
        "| target model, robot | condition | participant | predictive | reactive | wait pred. / react. = ratio (n) | "
        f"target error at the end, mm, median | from the 2nd in a stance | after {AFTER_HANDOVERS} reaches |",
        "|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for (model, condition), summary in summaries.items():
        for p in PARTICIPANTS:
            entry = summary[p]
            error = entry["predictive"]["target_error_mm_median"]
            rest = later[(model, condition)][p]
            lines.append(f"| {model} | {condition} | {p}{' (trained)' if p == 'p1' else ' (unseen)'} | "
                         f"{_cell(entry, 'predictive')} | {_cell(entry, 'reactive')} | {_wait(entry)} | "
                         f"{'-' if error is None else f'{error:.0f}'} | {_rate(rest['from_second'])} | "
                         f"{_rate(rest['after_10'])} |")
    lines += ["", "Goals (computed from the table):", *_goal_lines(summaries), *_calibration_goals(later), "",
              "What limits it:",
              *_limits(summaries), "", "The stop rule's change in predictive success (points, on against off):",
              *_rule_gains(summaries)]
    figures = {"reaches": REACHES, "trained_s": trained, "seconds": seconds, "committed_share": committed,
               "summaries": {f"{m}, {c}": s for (m, c), s in summaries.items()},
               "later": {f"{m}, {c}": v for (m, c), v in later.items()}}
    write_section(NAME, command, "\n".join(lines), figures)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--torso", action="store_true", help="also the models with the sternum band, worn")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder, ProcessPoolExecutor(max_workers=2) as pool:
        sets = [pool.submit(_train, folder, torso) for torso in ((False, True) if args.torso else (False,))]
        (models, trained), *torso = [s.result() for s in sets]
        torso_models = torso[0][0] if torso else None
        if torso:
            trained.update(torso[0][1])
        jobs = _jobs(models, torso_models, folder)
        runs = list(pool.map(_study, *zip(*jobs)))
    _report(runs, trained, "python benchmarks/bench_rendezvous_posterior.py" + (" --torso" if args.torso else ""))


if __name__ == "__main__":
    main()
