"""Where the rendezvous loses its successes: the same reaches and the same models under shoulders
from the model's own estimate to the true one at every sample.

LSTM-Pos on the quick armvec wrist model (as `imureach demo` trains them, seed 0; the default
campaign, which p2 and p3 are not in), 200 reaches per participant in one hand-over session each
per study seed (``--seeds``, default 2000; pooled over the seeds), predictive and reactive robots.
Conditions, each a run of `imureach rendezvous`:

- own: the model's own shoulder estimate (the shoulder prior);
- measured: the person's measures (arm scale, shoulder height; `--measured-body`);
- calibrated: the measures and self-calibration from every hand-over (`--self-calibrate`);
- known: the measures' arm scale and each reach's true shoulder at its start (`--shoulder-known`);
- tracked: the measures' arm scale and the true shoulder at every sample (`--shoulder-tracked`).

A given shoulder (calibrated, known) moves with the trunk's lean: with two bands the board's at the
reach's end (imureach.models.armvec.board_lean); both also run without it (`--no-trunk-lean`).
"measured, held" holds the model's own shoulder through each reach from its rest and moves it by
the lean as a given one (`--hold-shoulder`).

With ``--torso`` the armvec model that reads the sternum band (and estimates the trunk's lean from
it) runs the own, measured (and held), calibrated and known conditions too (the participants wear the band),
the last two with and without the lean added to the given shoulder, and calibrated without leaving
a stance where the band sees the trunk turned at a reach's start (hand-overs alone tell moves).
Success within 60 mm, % [Wilson 95 % CI]; the share from the second reach of a stance on (a
hand-over in that stance seen before); the target error at the reach's end (median). What each
shoulder costs is the difference to the next row.

    python benchmarks/bench_rendezvous_budget.py [--reaches 200] [--torso] [--seeds 2000,3000,4000]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import write_section  # noqa: E402

NAME = "rendezvous-budget"
PARTICIPANTS = ("p1", "p2", "p3")
CONDITIONS = {
    "own": {},
    "measured": {"measured_body": True},
    "calibrated": {"measured_body": True, "self_calibrate": True},
    "known": {"measured_body": True, "shoulder": "known"},
    "tracked": {"measured_body": True, "shoulder": "tracked"},
}
# a given shoulder moves with the trunk's lean: the one the model estimates from the sternum band,
# or, two bands, the board's at the reach's end (imureach.models.armvec.board_lean); "no lean"
# keeps it where it was at the reach's start (`rendezvous --no-trunk-lean`); "no turns":
# self-calibration follows stances by hand-overs alone, not by the trunk's turn at a reach's start
# too (OnlineConfig.new_stance_turn_deg None)
# "held": the model's own shoulder held through each reach from its rest, and moved by the lean
# (`rendezvous --hold-shoulder`)
VARIANTS = {"measured, held": {"hold_shoulder": True}, "calibrated, no lean": {"trunk_lean": False},
            "calibrated, no turns": {"online": "no turns"}, "known, no lean": {"trunk_lean": False}}
TWO_BAND_CONDITIONS = ("own", "measured", "measured, held", "calibrated", "calibrated, no lean", "known",
                       "known, no lean", "tracked")
TORSO_CONDITIONS = ("own", "measured", "measured, held", "calibrated", "calibrated, no lean", "calibrated, no turns",
                    "known", "known, no lean")
# the goals, p1 / p2 / p3, %: with the shoulder prior (measures or not), and with the shoulder known
# or calibrated
WAIT_GOAL = 0.6  # the predictive robot's waiting at most this share of the reactive one's
GOALS = {"own": (60, 55, 55), "measured": (60, 55, 55), "measured, held": (60, 55, 55), "calibrated": (90, 85, 85),
         "known": (90, 85, 85)}


def _train(folder: str, torso: bool) -> str:
    """LSTM-Pos (quick) on the quick armvec model, reading the sternum band or not: its folder."""
    import torch

    from imureach.models.armvec import ArmVecModelConfig
    from imureach.models.checkpoint import save_checkpoint
    from imureach.models.target import TargetModelConfig
    from imureach.sim.config import SimulatorConfig, TorsoConfig
    from imureach.sim.simulator import simulate_dataset
    from imureach.train.armvec import train_armvec
    from imureach.train.default_models import BEST_MOUNT_FRAME, best_wrist_training
    from imureach.train.profiles import training_profile
    from imureach.train.target import train_target

    torch.set_num_threads(1)
    dataset = simulate_dataset(SimulatorConfig(torso=TorsoConfig(enabled=torso)))
    profile = training_profile("quick").with_seed(0)
    config = ArmVecModelConfig(torso_inputs=torso, trunk_lean=torso, mount_frame=BEST_MOUNT_FRAME)
    wrist = train_armvec(dataset, config, best_wrist_training(profile.wrist), progress=False)
    target = train_target(dataset, wrist, TargetModelConfig(), profile.target, progress=False)
    return str(save_checkpoint(target, Path(folder) / ("lstm_pos_torso" if torso else "lstm_pos")))


def _study(model: str, condition: str, torso: bool, reaches: int, folder: str, seed: int) -> dict:
    import torch

    from imureach.models.checkpoint import load_checkpoint
    from imureach.robot.rendezvous import run_study
    from imureach.robot.study import StudyConfig

    torch.set_num_threads(1)
    started = time.perf_counter()
    base = condition.split(",")[0]
    changes = dict(VARIANTS.get(condition, {}))
    if changes.get("online") == "no turns":
        from imureach.calibration.online import OnlineConfig

        changes["online"] = OnlineConfig(new_stance_turn_deg=None)
    config = StudyConfig(reaches=reaches, torso=torso, seed=seed, **CONDITIONS[base], **changes)
    out = Path(folder) / f"{condition.replace(', ', '_').replace(' ', '_')}{'_torso' if torso else ''}_{seed}"
    result = run_study(load_checkpoint(model), config, out, condition, show_trials=0, progress=False)
    later = {}
    for person in PARTICIPANTS:
        mine = [t for t in result.trials if t.robot == "predictive" and t.participant == person and t.in_stance >= 1]
        later[person] = {"successes": sum(t.success for t in mine), "n": len(mine)}
    return {"condition": condition, "torso": torso, "seed": seed, "summary": result.summary, "later": later,
            "seconds": time.perf_counter() - started}


def pooled(runs: list[dict]) -> list[dict]:
    """One run per (condition, band) from its runs over the study seeds: successes and reaches summed
    (Wilson intervals on the sums), the target error the seeds' medians' median, each seed's
    predictive success kept (``per_seed``)."""
    groups: dict[tuple, list[dict]] = {}
    for run in runs:
        groups.setdefault((run["condition"], run["torso"]), []).append(run)
    out = []
    for (condition, torso), group in groups.items():
        summary = {}
        for person in PARTICIPANTS:
            summary[person] = {}
            for robot in ("predictive", "reactive"):
                entries = [r["summary"][person][robot] for r in group]
                n, wins = sum(e["n"] for e in entries), sum(e["successes"] for e in entries)
                errors = [e["target_error_mm_median"] for e in entries if e["target_error_mm_median"] is not None]
                summary[person][robot] = {"n": n, "successes": wins, "success": wins / n if n else 0.0,
                                          "ci95": list(_wilson(wins, n)),
                                          "target_error_mm_median": float(np.median(errors)) if errors else None}
            summary[person]["wait_ratio"] = _pooled_wait_ratio([r["summary"][person]["paired_wait"] for r in group])
        later = {p: {k: sum(r["later"][p][k] for r in group) for k in ("successes", "n")} for p in PARTICIPANTS}
        per_seed = {r["seed"]: {p: r["summary"][p]["predictive"]["success"] for p in PARTICIPANTS} for r in group}
        out.append({"condition": condition, "torso": torso, "summary": summary, "later": later, "per_seed": per_seed,
                    "seconds": sum(r["seconds"] for r in group)})
    return out


def _pooled_wait_ratio(waits: list[dict]) -> float | None:
    """The predictive robot's mean waiting over the reactive one's on the reaches where both
    succeeded, over every seed's such reaches together (None: none)."""
    n = sum(w["n"] for w in waits)
    if not n:
        return None
    predictive = sum(w["predictive_mean_s"] * w["n"] for w in waits if w["n"])
    reactive = sum(w["reactive_mean_s"] * w["n"] for w in waits if w["n"])
    return predictive / reactive if reactive > 0 else None


def _wilson(successes: int, n: int) -> tuple[float, float]:
    from imureach.robot.report import wilson

    return wilson(successes, n)


def _cell(rate: float, low: float, high: float) -> str:
    return f"{100 * rate:.1f} [{100 * low:.0f}, {100 * high:.0f}]"


def _success(run: dict, person: str, robot: str = "predictive") -> float:
    return run["summary"][person][robot]["success"]


def report(runs: list[dict], reaches: int, seeds: list[int]) -> str:
    lines = ["LSTM-Pos on the quick armvec wrist model (seed 0, trained on p1's default campaign), "
             f"{reaches} reaches per participant and study seed in one hand-over session each (study seeds "
             f"{', '.join(map(str, seeds))}: {len(seeds) * reaches} reaches per participant), the same reaches "
             "in every condition. Success within 60 mm, % [Wilson 95 % CI] over the seeds' reaches together; "
             "*per seed*: the predictive robot's success in each seed's session; *from 2nd*: the predictive robot's "
             "success from the second reach of each stance on; *end error*: the predictive robot's target error "
             "at the reach's end, median (the seeds' medians' median), mm; *wait ratio*: the predictive robot's "
             "mean waiting after the motion's end over the reactive robot's, on the reaches where both succeed "
             "(goal at most 0.6). Conditions: own = the model's shoulder "
             "estimate; measured = the person's measures; calibrated = measures + self-calibration from the "
             "hand-overs; known = measures' "
             "arm scale + each reach's true shoulder at its start; tracked = the same + the true shoulder at every "
             "sample (the trunk's lean too); *no lean*: no lean added to a given shoulder (the torso band's, or with "
             "two bands the board's at the reach's end: the line from the shoulder along the arm to the hand's "
             "plane); *no "
             "turns*: self-calibration leaves a stance only where a hand-over disagrees, not where the torso band "
             "sees the trunk turned at a reach's start; *held*: the model's own shoulder held through each reach at "
             "its mean over the rest before it (0.15 s) and moved by the lean. Studies: "
             + ", ".join(f"{r['condition']}{' (torso)' if r['torso'] else ''} {r['seconds']:.0f} s" for r in runs)
             + " (all seeds; 2 shared cores).", "",
             "| wrist model | condition | participant | predictive | per seed | reactive | from 2nd | end error "
             "| wait ratio |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for run in runs:
        for person in PARTICIPANTS:
            entry = run["summary"][person]
            later = run["later"][person]
            low, high = _wilson(later["successes"], later["n"])
            rate = later["successes"] / later["n"] if later["n"] else math.nan
            error = entry["predictive"]["target_error_mm_median"]
            cells = [_cell(entry[r]["success"], *entry[r]["ci95"]) for r in ("predictive", "reactive")]
            per_seed = " / ".join(f"{100 * by_person[person]:.1f}" for by_person in run["per_seed"].values())
            lines.append(f"| armvec{' + torso' if run['torso'] else ''} | {run['condition']} | {person} | "
                         f"{cells[0]} | {per_seed} | {cells[1]} | {_cell(rate, low, high)} | "
                         f"{'-' if error is None else f'{error:.0f}'} | {_ratio(entry.get('wait_ratio'))} |")
    lines += ["", *findings(runs)]
    return "\n".join(lines) + "\n"


def findings(runs: list[dict]) -> list[str]:
    """Computed from the table: what the shoulder costs at each step, and the goals."""
    two_band = {r["condition"]: r for r in runs if not r["torso"]}
    order = [c for c in CONDITIONS if c in two_band]
    lines = []
    for better, worse in zip(order[::-1], order[::-1][1:]):
        gaps = ", ".join(f"{p} {100 * (_success(two_band[better], p) - _success(two_band[worse], p)):+.1f}"
                         for p in PARTICIPANTS)
        lines.append(f"- {better} minus {worse} (predictive success, points): {gaps}.")
    torso = {r["condition"]: r for r in runs if r["torso"]}
    for condition in (c for c in torso if c in two_band):
        gains = ", ".join(f"{p} {100 * (_success(torso[condition], p) - _success(two_band[condition], p)):+.1f}"
                          for p in PARTICIPANTS)
        lines.append(f"- With the torso band minus without, {condition} (points): {gains}.")
    for band, by_condition in (("two bands, the board's", two_band), ("torso band", torso)):
        for condition in (c for c in by_condition if f"{c}, no lean" in by_condition):
            plain = by_condition[f"{condition}, no lean"]
            gains = ", ".join(f"{p} {100 * (_success(by_condition[condition], p) - _success(plain, p)):+.1f}"
                              for p in PARTICIPANTS)
            lines.append(f"- The trunk's lean added to the given shoulder, {condition} ({band}; points): {gains}.")
    for band, by_condition in (("two bands", two_band), ("torso band", torso)):
        if "measured" in by_condition and "measured, held" in by_condition:
            held, plain = by_condition["measured, held"], by_condition["measured"]
            gains = ", ".join(f"{p} {100 * (_success(held, p) - _success(plain, p)):+.1f}" for p in PARTICIPANTS)
            lines.append(f"- The own shoulder held through the reach, measured ({band}; points): {gains}.")
    if "calibrated" in torso and "calibrated, no turns" in torso:
        plain = torso["calibrated, no turns"]
        gains = ", ".join(f"{p} {100 * (_success(torso['calibrated'], p) - _success(plain, p)):+.1f}"
                          for p in PARTICIPANTS)
        lines.append(f"- Stances left as the torso band saw the trunk turn, calibrated (points): {gains}.")
    for band, by_condition in (("", two_band), (", with the torso band", torso)):
        for condition in (c for c in GOALS if c in by_condition):
            lines.append(_goal_line(by_condition[condition], f"{condition}{band}", GOALS[condition]))
        if "calibrated" in by_condition:  # from the second hand-over of a stance on: at least 90 % each
            later = by_condition["calibrated"]["later"]
            rates = {p: later[p]["successes"] / later[p]["n"] for p in PARTICIPANTS if later[p]["n"]}
            missed = [p for p, rate in rates.items() if rate < 0.9]
            lines.append(f"- Goal, calibrated{band}, from the second reach of a stance on: "
                         + ", ".join(f"{p} {100 * rate:.1f} %" for p, rate in rates.items()) + " (goal 90): "
                         + ("met." if not missed else f"not met for {', '.join(missed)}."))
    return lines


def _ratio(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _goal_line(run: dict, label: str, goals: tuple[int, ...]) -> str:
    met = [100 * _success(run, p) >= g for p, g in zip(PARTICIPANTS, goals)]
    shown = ", ".join(f"{p} {100 * _success(run, p):.1f} % (goal {g})" for p, g in zip(PARTICIPANTS, goals))
    missed = [p for p, m in zip(PARTICIPANTS, met) if not m]
    waits = [run["summary"][p].get("wait_ratio") for p in PARTICIPANTS]
    slow = [p for p, w in zip(PARTICIPANTS, waits) if w is None or w > WAIT_GOAL]
    return (f"- Goal, {label}: {shown}: " + ("met" if not missed else f"not met for {', '.join(missed)}")
            + f"; waiting predictive / reactive {' / '.join(_ratio(w) for w in waits)} (goal at most {WAIT_GOAL}): "
            + ("met." if not slow else f"not met for {', '.join(slow)}."))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reaches", type=int, default=200)
    parser.add_argument("--torso", action="store_true", help="also the armvec model reading the sternum band")
    parser.add_argument("--seeds", default="2000", help="study seeds, comma-separated (each a session per participant)")
    parser.add_argument("--report-only", action="store_true",
                        help="write the section again from benchmarks/results/rendezvous-budget.json (the runs the "
                             "last run kept), running nothing; its command is that run's")
    args = parser.parse_args()
    if args.report_only:
        _report_again()
        return
    seeds = [int(seed) for seed in args.seeds.split(",")]
    with tempfile.TemporaryDirectory() as folder:
        with ProcessPoolExecutor(max_workers=2) as pool:
            bands = [False, True] if args.torso else [False]
            models = dict(zip(bands, pool.map(_train, [folder] * len(bands), bands)))
            plan = [(c, False, seed) for c in TWO_BAND_CONDITIONS for seed in seeds] + (
                [(c, True, seed) for c in TORSO_CONDITIONS for seed in seeds] if args.torso else [])
            runs = list(pool.map(_study, [models[t] for _, t, _ in plan], [c for c, _, _ in plan],
                                 [t for _, t, _ in plan], [args.reaches] * len(plan), [folder] * len(plan),
                                 [seed for _, _, seed in plan]))
    body = report(pooled(runs), args.reaches, seeds)
    print(body)
    command = (f"python benchmarks/bench_rendezvous_budget.py --reaches {args.reaches}" + (" --torso" * args.torso)
               + (f" --seeds {args.seeds}" if seeds != [2000] else ""))
    write_section(NAME, command, body, {"runs": runs, "seeds": seeds})


def _report_again() -> None:
    import json

    record = json.loads((Path(__file__).resolve().parent / "results" / f"{NAME}.json").read_text())
    runs, seeds = record["results"]["runs"], record["results"]["seeds"]
    reaches = runs[0]["summary"]["p1"]["predictive"]["n"]
    body = report(pooled(runs), reaches, seeds)
    print(body)
    write_section(NAME, record["command"], body, record["results"])


if __name__ == "__main__":
    main()
