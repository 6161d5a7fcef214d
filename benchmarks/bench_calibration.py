"""Calibration and self-calibration in the rendezvous study (docs/calibration.md), one run.

The quick armvec models (LSTM-Pos on the armvec wrist model, as `imureach demo` trains them) on
200 reaches per participant, each participant's reaches one hand-over session in order (a stance
kept for 4-12 reaches). Conditions, on the same reaches: the study as it was (reaches shuffled
from three donnings, a new stance every reach), no calibration, K = 1, 3, 5 touches, self-
calibration from the hand-overs (alone and after 5 touches), with and without the participant's
measures (arm scale and shoulder height), and each reach's true shoulder given (the reference). The
learning curve: success against the reaches into the session, and from the second reach in a
stance block. Writes its section of docs/benchmarks.md and the figure
docs/figures/calibration_curve.png.
"""

from __future__ import annotations

import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import write_section  # noqa: E402

from imureach.robot.report import wilson  # noqa: E402

REACHES = 200
PARTICIPANTS = ("p1", "p2", "p3")
# name -> StudyConfig changes
CONDITIONS = {
    "shuffled, none": {"session": "shuffled"},
    "none": {},
    "K = 1": {"touches": 1},
    "K = 3": {"touches": 3},
    "K = 5": {"touches": 5},
    "K = 5, body from touches": {"touches": 5, "fit_body": True},
    "self-calibration": {"self_calibrate": True},
    "self-calibration, no touch slope": {"self_calibrate": True, "online": "no slope"},
    "self-calibration, arm scale from hand-overs": {"self_calibrate": True, "online": "learn scale"},
    "K = 5 + self-calibration": {"touches": 5, "self_calibrate": True},
    "K = 5, body from touches + self-calibration": {"touches": 5, "fit_body": True, "self_calibrate": True},
    "measured body": {"measured_body": True},
    "measured body, K = 5": {"measured_body": True, "touches": 5},
    "measured body + self-calibration": {"measured_body": True, "self_calibrate": True},
    "measured body + self-calibration, arm scale from hand-overs": {"measured_body": True, "self_calibrate": True,
                                                                     "online": "learn scale"},
    "measured body, K = 5 + self-calibration": {"measured_body": True, "touches": 5, "self_calibrate": True},
    "shoulder known": {"shoulder": "known"},
}
FIGURE = Path(__file__).resolve().parent.parent / "docs" / "figures" / "calibration_curve.png"


def _run(model: str, name: str, folder: str) -> tuple[str, dict, list[dict], float]:
    import torch

    from imureach.models.checkpoint import load_checkpoint
    from imureach.robot.rendezvous import run_study
    from imureach.robot.study import StudyConfig

    torch.set_num_threads(1)
    started = time.perf_counter()
    changes = dict(CONDITIONS[name])
    if changes.get("online") in ("no slope", "learn scale"):
        from imureach.calibration.online import OnlineConfig

        # hand-overs that keep the arm vector at the profile's scale; or that fit it (OnlineConfig.learn_scale)
        changes["online"] = (OnlineConfig(slope_after_contact=False) if changes["online"] == "no slope"
                             else OnlineConfig(learn_scale=True))
    config = StudyConfig(reaches=REACHES, **changes)
    result = run_study(load_checkpoint(model), config, Path(folder) / f"study-{list(CONDITIONS).index(name)}", name,
                       show_trials=1, progress=False)
    trials = [t.to_dict() for t in result.trials if t.robot == "predictive"]
    return name, result.summary, trials, time.perf_counter() - started


def _rate(trials: list[dict]) -> tuple[float, float, float, int]:
    wins, n = sum(t["success"] for t in trials), len(trials)
    low, high = wilson(wins, n)
    return (wins / n if n else float("nan")), low, high, n


def _pct(trials: list[dict]) -> str:
    rate, low, high, n = _rate(trials)
    return "-" if not n else f"{100 * rate:.1f} [{100 * low:.0f}, {100 * high:.0f}]"


def _curve(trials: list[dict], bins: int = 5) -> list[tuple[str, float, float, float]]:
    """Success by the reach's place in the session, in ``bins`` equal spans."""
    edges = np.linspace(0, REACHES, bins + 1).astype(int)
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        rate, low, high, _ = _rate([t for t in trials if a <= t["reach"] < b])
        out.append((f"{a + 1}-{b}", rate, low, high))
    return out


def _arm_errors(model: str) -> dict[str, dict[str, float]]:
    """Per participant, at the end of each study reach (10 samples after the motion ends): the arm
    vector's error (RMS, mm) and the wrist's mean vertical bias (mm, the model's own shoulder),
    without and with their measures (profile_from_body)."""
    import torch

    from imureach.calibration.apply import arm_scale_for, height_shift_for
    from imureach.models.body import body_of
    from imureach.models.checkpoint import load_checkpoint
    from imureach.robot.study import StudyConfig
    from imureach.sim.config import PAPER_PARTICIPANTS
    from imureach.sim.reaches import study_reaches
    from imureach.stream.predictor import PredictorConfig, StreamingPredictor

    torch.set_num_threads(1)
    checkpoint = load_checkpoint(model)
    predictor = StreamingPredictor(checkpoint, PredictorConfig(onset="none"))
    out = {}
    for person in PARTICIPANTS:
        reaches = study_reaches(person, REACHES, StudyConfig().seed, "handover")
        rows = np.arange(len(reaches))
        end = np.minimum(np.ceil(reaches.motion_end_s * reaches.sample_rate_hz).astype(int) + 10,
                         reaches.imu.shape[1] - 1)
        arm = np.array([predictor.wrist_estimate(reaches.imu[e, end[e]], np.zeros(3)) for e in rows])
        own = np.array([predictor.wrist_estimate(reaches.imu[e, end[e]]) for e in rows])
        truth = reaches.wrist[rows, end] - reaches.shoulder[rows, end]
        body = tuple(float(v) for v in body_of(PAPER_PARTICIPANTS[person]))
        scale, shift = arm_scale_for(checkpoint, body), height_shift_for(checkpoint, body)
        measured = own - arm + shift + scale * arm

        def rms(estimate: np.ndarray) -> float:
            return float(1000 * np.sqrt(np.mean(np.sum((estimate - truth) ** 2, axis=1))))

        def bias(wrist: np.ndarray) -> float:
            return float(1000 * np.mean(wrist[:, 2] - reaches.wrist[rows, end, 2]))

        out[person] = {"scale": scale, "shift_mm": 1000 * float(shift[2]), "without_mm": rms(arm),
                       "with_mm": rms(scale * arm), "bias_without_mm": bias(own), "bias_with_mm": bias(measured)}
    return out


def _touch_bodies(model: str, touches: int = 5) -> dict:
    """Per participant: the arm scale and height their first ``touches`` study reaches measure
    (imureach.robot.handover.calibrate), beside the truth; and the model's touch slope."""
    import torch

    from imureach.calibration.apply import arm_scale_for
    from imureach.calibration.fit import MEASURED_PERSON_SD_M, PERSON_SD_M, stance_weight
    from imureach.models.body import body_of
    from imureach.models.checkpoint import load_checkpoint
    from imureach.robot.handover import calibrate
    from imureach.robot.study import StudyConfig
    from imureach.sim.config import PAPER_PARTICIPANTS
    from imureach.sim.reaches import study_reaches
    from imureach.stream.predictor import PredictorConfig, StreamingPredictor

    torch.set_num_threads(1)
    checkpoint = load_checkpoint(model)
    out = {}
    for person in PARTICIPANTS:
        predictor = StreamingPredictor(checkpoint, PredictorConfig(onset="none"))
        session = study_reaches(person, REACHES + touches, StudyConfig().seed, "handover")  # as the study draws it
        profile = calibrate(predictor, checkpoint, session, touches, fit_body=True)
        body = tuple(float(v) for v in body_of(PAPER_PARTICIPANTS[person]))
        out[person] = {"scale": profile.arm_scale, "true_scale": arm_scale_for(checkpoint, body),
                       "height_m": profile.body_m[0], "true_height_m": body[0], "source": profile.body_source}
    stance = checkpoint.wrist.model.shoulder_std.numpy().astype(float)
    return {"slope": checkpoint.wrist.metrics["touch_slope"]["slope"], "participants": out,
            "stance_sd_m": stance.tolist(),
            "weights": {str(k): stance_weight(PERSON_SD_M, stance, k).tolist() for k in (1, 3, 5)},
            "measured_weights": stance_weight(MEASURED_PERSON_SD_M, stance, 5).tolist()}


def _mm3(values) -> str:
    return " / ".join(f"{1000 * v:.0f}" for v in values)


def _w3(values) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in values) + ")"


PLOTTED = ("none", "K = 5", "self-calibration", "measured body + self-calibration")


def _plot(curves: dict[str, dict[str, list]]) -> None:
    """The learning curve: ``curves[condition][participant]``, as _curve gives them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(PARTICIPANTS), figsize=(12, 3.6), sharey=True)
    for axis, person in zip(axes, PARTICIPANTS):
        for name in PLOTTED:
            curve = curves[name][person]
            x = np.arange(len(curve))
            axis.errorbar(x, [100 * c[1] for c in curve], yerr=[[100 * (c[1] - c[2]) for c in curve],
                                                              [100 * (c[3] - c[1]) for c in curve]],
                          marker="o", capsize=3, label=name)
            axis.set_xticks(x, [c[0] for c in curve])
        axis.set_title(f"{person}{' (trained)' if person == 'p1' else ' (unseen)'}")
        axis.set_xlabel("reaches into the session")
        axis.grid(alpha=0.3)
    axes[0].set_ylabel("predictive success, % (95 % CI)")
    axes[-1].legend(fontsize=8)
    figure.tight_layout()
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(FIGURE, dpi=110)


def main() -> None:
    from imureach.train.default_models import train_default_models

    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        model = str(train_default_models(Path(folder) / "quick", "quick", wrist_kind="armvec"))
        trained = time.perf_counter() - started
        with ProcessPoolExecutor(max_workers=2) as pool:
            runs = list(pool.map(_run, [model] * len(CONDITIONS), list(CONDITIONS), [folder] * len(CONDITIONS)))
        arms = _arm_errors(model)
        bodies = _touch_bodies(model)
    summaries = {name: summary for name, summary, _, _ in runs}
    by = {name: trials for name, _, trials, _ in runs}
    seconds = {name: s for name, _, _, s in runs}
    curves = {n: {p: _curve([t for t in by[n] if t["participant"] == p]) for p in PARTICIPANTS} for n in CONDITIONS}
    _plot(curves)
    lines = [
        f"{REACHES} reaches per participant after any calibration touches (seed 2000), LSTM-Pos on the armvec wrist "
        f"model trained as `imureach demo` trains it (quick profile, p1 only; training {trained:.0f} s), through the "
        "streaming predictor into the planner; predictive robot's success within 60 mm, % [Wilson 95 % CI]. "
        "*none* to *self-calibration*: one hand-over session per participant, in order, a stance kept for 4-12 "
        "reaches; *shuffled*: the study as it was before, reaches picked from three donnings with a new stance "
        "every reach. Touches: the participant's first K reaches, each labelled by its cell (not motion capture), "
        "read as hand-overs are (the arm vector at the model's touch slope); their robust mean is the correction "
        "of the stance they were made in, and the profile's is the person's in every stance: the prior (none, or "
        "the measures') moved towards it per axis by how much one stance tells of the person (the weights "
        "below); *body from touches*: the arm's scale fitted to the touches' differences too (divided by the "
        "model's touch slope, with a population prior), the height where the correction puts the shoulder. "
        "Self-calibration: a hand-over "
        "wherever the robot came within 150 mm, labelled "
        "by the wrist there plus 10 mm of grasp scatter; it sets the armvec model's shoulder for the current stance, "
        "and from the first hand-over on scales the arm vector by the model's touch slope too (the next reach's "
        "wrist is the hand-over's plus the arm vector's change, which the model understates; *no touch slope*: "
        "without; *arm scale from hand-overs*: the hand-overs' differences within each stance fit that scale, "
        "with a prior about it, `OnlineConfig.learn_scale`). "
        "Measured body: the participant's height and arm lengths correct the armvec model (the arm vector scaled "
        "to their arm, the shoulder moved by 0.818 x their height over the training body's). "
        "Study time per condition: " + ", ".join(f"{n} {s:.0f} s" for n, s in seconds.items()) + " (2 shared cores, "
        "two conditions at a time).",
        "",
        "| condition | p1 (trained) | p2 (unseen) | p3 (unseen) | p2, p3 minus p1 (points) | from the 2nd reach in a "
        "stance: p1 / p2 / p3 |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name in CONDITIONS:
        trials = by[name]
        mine = {p: [t for t in trials if t["participant"] == p] for p in PARTICIPANTS}
        rates = {p: _rate(mine[p])[0] for p in PARTICIPANTS}
        later = "-" if CONDITIONS[name].get("session") == "shuffled" else " / ".join(  # a stance per reach there
            _pct([t for t in mine[p] if t["in_stance"] >= 1]) for p in PARTICIPANTS)
        gap = ", ".join(f"{100 * (rates[p] - rates['p1']):+.1f}" for p in ("p2", "p3"))
        lines.append(f"| {name} | {' | '.join(_pct(mine[p]) for p in PARTICIPANTS)} | {gap} | {later} |")
    lines += ["", "The touches' weight per axis (x across, y towards the board, z up; "
                  "imureach.calibration.fit.stance_weight, the model's own shoulder error "
                  f"{_mm3(bodies['stance_sd_m'])} mm as a stance's scatter): K = 1 / 3 / 5 without measures "
                  + " / ".join(_w3(bodies["weights"][str(k)]) for k in (1, 3, 5))
                  + f"; with measures, K = 5: {_w3(bodies['measured_weights'])}.", ""]
    lines += ["The body 5 touches measure (the participant's first 5 reaches of the session; the model's touch "
              f"slope {bodies['slope']:.3f}):", "",
              "| participant | arm scale, fitted | true | height, fitted (m) | true |", "|---|---:|---:|---:|---:|",
              *(f"| {p} | {b['scale']:.3f} | {b['true_scale']:.3f} | {b['height_m']:.3f} | {b['true_height_m']:.3f} |"
                for p, b in bodies["participants"].items())]
    lines += ["", "At the end of the reach (10 samples after the motion ends, the study's reaches), without and with "
                  "each participant's measures: the arm vector's error (RMS, mm) and the wrist's mean vertical bias "
                  "(mm, with the model's own shoulder estimate):", "",
              "| participant | arm scale | shoulder moved, mm | arm vector, without | with | vertical bias, without "
              "| with |", "|---|---:|---:|---:|---:|---:|---:|",
              *(f"| {p} | {a['scale']:.3f} | {a['shift_mm']:+.0f} | {a['without_mm']:.1f} | {a['with_mm']:.1f} | "
                f"{a['bias_without_mm']:+.1f} | {a['bias_with_mm']:+.1f} |" for p, a in arms.items()),
              "", f"The learning curve (success against reaches into the session): "
                  f"[docs/figures/{FIGURE.name}](figures/{FIGURE.name}).", "", "Goals:"]
    lines += _goals(by)
    figures = {"reaches": REACHES, "summaries": summaries, "seconds": seconds, "training_s": trained, "arms": arms,
               "touch_bodies": bodies, "curves": curves}
    write_section("calibration", "python benchmarks/bench_calibration.py", "\n".join(lines), figures)


def _goals(by: dict[str, list[dict]]) -> list[str]:
    uncalibrated = _rate([t for t in by["none"] if t["participant"] == "p1"])[0]
    lines = []
    for name in ("K = 5", "K = 5, body from touches", "self-calibration", "K = 5 + self-calibration",
                 "K = 5, body from touches + self-calibration", "measured body, K = 5",
                 "measured body + self-calibration", "measured body, K = 5 + self-calibration"):
        rates = {p: _rate([t for t in by[name] if t["participant"] == p])[0] for p in PARTICIPANTS}
        within = all(rates[p] >= rates["p1"] - 0.05 for p in ("p2", "p3"))
        unhurt = rates["p1"] >= uncalibrated - 0.05
        verdict = "met" if within and unhurt else ("not met: p1 falls below its uncalibrated success"
                                                   if within else "not met")
        lines.append(f"- {name}: p2 and p3 within 5 points of p1, p1 not hurt (within 5 points of its "
                     f"{100 * uncalibrated:.1f} % uncalibrated): {verdict} "
                     f"({', '.join(f'{p} {100 * r:.1f} %' for p, r in rates.items())}).")
    for fitted, fixed in (("self-calibration, arm scale from hand-overs", "self-calibration"),
                          ("measured body + self-calibration, arm scale from hand-overs",
                           "measured body + self-calibration")):
        rates = {name: {p: _rate([t for t in by[name] if t["participant"] == p])[0] for p in PARTICIPANTS}
                 for name in (fitted, fixed)}
        gains = ", ".join(f"{p} {100 * (rates[fitted][p] - rates[fixed][p]):+.1f}" for p in PARTICIPANTS)
        lines.append(f"- The arm scale fitted to the hand-overs, {fixed} (points): {gains}.")
    for name in ("self-calibration", "K = 5 + self-calibration", "measured body + self-calibration",
                 "measured body, K = 5 + self-calibration"):
        later = {p: _rate([t for t in by[name] if t["participant"] == p and t["in_stance"] >= 1])[0]
                 for p in PARTICIPANTS}
        met = all(r >= 0.90 for r in later.values())
        lines.append(f"- {name}: at least 90 % from the second hand-over in a stance for every participant: "
                     f"{'met' if met else 'not met'} ({', '.join(f'{p} {100 * r:.1f} %' for p, r in later.items())}).")
    return lines


if __name__ == "__main__":
    if sys.argv[1:] == ["--replot"]:  # the figure again from the last run's numbers (benchmarks/results)
        import json

        _plot(json.loads((Path(__file__).parent / "results" / "calibration.json").read_text())["results"]["curves"])
    else:
        main()
