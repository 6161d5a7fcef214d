"""The torso band end to end: target error against motion phase and rendezvous success, with and
without it, one run on the same reaches.

The default campaign simulated with the sternum band (the arm's readings, markers and targets are
those of the campaign without it). Per training seed: the armvec wrist model without and with torso
inputs, trained as the quick profile trains the best wrist model, and LSTM-Pos on each (quick
profile; the torso model's LSTM-Pos trains on its estimates with the torso). Reports the test
split's wrist error and the target error at points of the motion (mean over the seeds, 95 %
t-interval, the difference paired by seed); and, with the first seed's models, the rendezvous study
(200 reaches per participant, one hand-over session each, the sternum band worn in the torso
condition: `imureach rendezvous --torso`), predictive and reactive robots.

    python benchmarks/bench_torso_rendezvous.py [--seeds 3] [--reaches 200]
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
from bench_wrist_budget import interval  # noqa: E402

NAME = "torso-rendezvous"
PHASES = (25.0, 50.0, 75.0, 100.0)
PARTICIPANTS = ("p1", "p2", "p3")
MODELS = ("without the torso", "with the torso")


def _train(folder: Path, seed: int) -> dict[str, str]:
    """LSTM-Pos on the armvec model without and with torso inputs, for one seed: name -> folder."""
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
    dataset = simulate_dataset(SimulatorConfig(torso=TorsoConfig(enabled=True)))
    profile = training_profile("quick").with_seed(seed)
    out = {}
    for name, torso in zip(MODELS, (False, True)):
        wrist = train_armvec(dataset, ArmVecModelConfig(torso_inputs=torso, mount_frame=BEST_MOUNT_FRAME),
                             best_wrist_training(profile.wrist), progress=False)
        target = train_target(dataset, wrist, TargetModelConfig(), profile.target, progress=False)
        out[name] = str(save_checkpoint(target, folder / f"seed{seed}" / name.replace(" ", "_")))
    return out


def _errors(models: dict[str, str]) -> dict[str, dict]:
    """Test split: each model's wrist error and target error at the phases."""
    import torch

    from imureach.eval.evaluate import evaluate_checkpoint
    from imureach.models.checkpoint import load_checkpoint
    from imureach.sim.config import SimulatorConfig, TorsoConfig
    from imureach.sim.simulator import simulate_dataset

    torch.set_num_threads(1)
    dataset = simulate_dataset(SimulatorConfig(torso=TorsoConfig(enabled=True)))
    out = {}
    for name, folder in models.items():
        target = load_checkpoint(folder)
        summary = evaluate_checkpoint(target, dataset).summary
        wrist = evaluate_checkpoint(target.wrist, dataset).summary
        out[name] = {"wrist_mm": wrist.mean_mm, "t1_mm": summary.at_times_mm.get("1"),
                     **{f"phase{p:g}_mm": summary.at_phase_mm(p) for p in PHASES},
                     **{f"phase{p:g}_covered": summary.by_phase_covered[summary.phase_pct.index(p)] for p in PHASES}}
    return out


def _study(model: str, name: str, reaches: int, folder: str) -> tuple[str, dict, float]:
    import torch

    from imureach.models.checkpoint import load_checkpoint
    from imureach.robot.rendezvous import run_study
    from imureach.robot.study import StudyConfig

    torch.set_num_threads(1)
    started = time.perf_counter()
    config = StudyConfig(reaches=reaches, torso=name == "with the torso")
    result = run_study(load_checkpoint(model), config, Path(folder) / name.replace(" ", "_"), name,
                       show_trials=1, progress=False)
    return name, result.summary, time.perf_counter() - started


def _ci(values: list) -> str:
    if any(v is None for v in values):
        return "-"
    s = interval(values)
    return f"{s['mean']:.1f}" + ("" if s["low"] is None else f" [{s['low']:.1f}, {s['high']:.1f}]")


def report(errors: list[dict], studies: dict, seconds: dict, reaches: int) -> str:
    lines = [f"The default campaign with the sternum band, {len(errors)} training seeds; LSTM-Pos (quick profile) "
             "on the armvec wrist model without and with torso inputs (quick, in the mount's frames, every-epoch "
             "selection). Test split, mm, mean over the seeds [95 % t-interval]; the difference paired by seed "
             "(with minus without). LSTM-Pos predicts from its first window (1 s): a phase some reaches have not "
             "reached by then is a mean over the others (share in brackets, first seed).", "",
             "| wrist model | wrist error | " + " | ".join(f"target at {p:g} %" for p in PHASES) + " | t = 1 s |",
             "|---|---|" + "---|" * (len(PHASES) + 1)]
    for name in MODELS:
        rows = [e[name] for e in errors]
        cells = [_ci([r[f"phase{p:g}_mm"] for r in rows])
                 + ("" if rows[0][f"phase{p:g}_covered"] in (1.0, 0.0) else
                    f" ({100 * rows[0][f'phase{p:g}_covered']:.0f} %)") for p in PHASES]
        lines.append(f"| armvec, {name} | {_ci([r['wrist_mm'] for r in rows])} | " + " | ".join(cells)
                     + f" | {_ci([r['t1_mm'] for r in rows])} |")
    diff = [{k: (e[MODELS[1]][k] - e[MODELS[0]][k]) if e[MODELS[1]][k] is not None and e[MODELS[0]][k] is not None
             else None for k in e[MODELS[0]]} for e in errors]
    lines.append("| difference | " + _ci([d["wrist_mm"] for d in diff]) + " | "
                 + " | ".join(_ci([d[f"phase{p:g}_mm"] for d in diff]) for p in PHASES)
                 + f" | {_ci([d['t1_mm'] for d in diff])} |")
    lines += ["", f"Rendezvous study, the first seed's models, {reaches} reaches per participant (seed 2000, one "
              "hand-over session each; the sternum band worn with the torso model), success within 60 mm, % "
              "[Wilson 95 % CI]. Studies: " + ", ".join(f"{k} {v:.0f} s" for k, v in seconds.items())
              + " (2 shared cores).", "",
              "| wrist model | participant | predictive | reactive | target error at the end, mm, median |",
              "|---|---|---:|---:|---:|"]
    for name in MODELS:
        for p in PARTICIPANTS:
            entry = studies[name][p]

            def pct(robot: str) -> str:
                r = entry[robot]
                return f"{100 * r['success']:.1f} [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"

            error = entry["predictive"]["target_error_mm_median"]
            lines.append(f"| armvec, {name} | {p} | {pct('predictive')} | {pct('reactive')} | "
                         f"{'-' if error is None else f'{error:.0f}'} |")
    def success(name: str, person: str) -> float:
        return studies[name][person]["predictive"]["success"]

    gains = ", ".join(f"{p} {100 * (success(MODELS[1], p) - success(MODELS[0], p)):+.1f}" for p in PARTICIPANTS)
    lines += ["", f"Predictive success with the torso band minus without (points): {gains}."]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--reaches", type=int, default=200)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        with ProcessPoolExecutor(max_workers=2) as pool:
            trained = list(pool.map(_train, [Path(folder)] * args.seeds, range(args.seeds)))
            errors = list(pool.map(_errors, trained))
            runs = list(pool.map(_study, [trained[0][m] for m in MODELS], MODELS, [args.reaches] * 2,
                                 [folder] * 2))
    studies = {name: summary for name, summary, _ in runs}
    seconds = {name: s for name, _, s in runs}
    body = report(errors, studies, seconds, args.reaches)
    print(body)
    write_section(NAME, f"python benchmarks/bench_torso_rendezvous.py --seeds {args.seeds} --reaches {args.reaches}",
                  body, {"errors": errors, "studies": studies, "seconds": seconds})


if __name__ == "__main__":
    main()
