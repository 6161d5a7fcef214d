"""``imureach rendezvous``: the whole study in one call, printed and written to a folder."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from imureach.errors import InputError
from imureach.models.body import reference_body
from imureach.models.registry import WRIST, model_kind
from imureach.robot.report import success_table, summarize, write_results
from imureach.robot.study import StudyConfig, Trial, make_predictor, make_robot, participant_measures, run_participant
from imureach.sim.reaches import Reaches, study_reaches
from imureach.viz.robot import plot_distributions, plot_trial_frames


@dataclass(frozen=True)
class StudyResult:
    summary: dict
    table: list[str]
    files: list[Path]
    trials: list[Trial]


def run_study(checkpoint, config: StudyConfig, out: Path, model_note: str, show_trials: int = 3,
              progress: bool = True, profiles: dict | None = None, view=None) -> StudyResult:
    """``profiles``: participant -> their profile (imureach.calibration), which starts their session
    in place of calibration touches; ``view``: every reach drawn in 3-D as it is played
    (imureach.viz.rerun_study.StudyView; ``rendezvous --rerun``), or None."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one sample at a time: more threads only spin against each other
    try:
        return _run_study(checkpoint, config, out, model_note, show_trials, progress, profiles or {}, view)
    finally:
        torch.set_num_threads(threads)


def participant_body(checkpoint, name: str) -> tuple[float, float, float] | None:
    """The paper's participant ``name``'s body (m) where the checkpoint's wrist model takes one: the
    study knows each person's measures, as a lab measures them before a session."""
    wrist = checkpoint if checkpoint.family == WRIST else checkpoint.wrist
    if wrist is None or reference_body(wrist.model) is None:
        return None
    return participant_measures(name)


def check_shoulder_known(checkpoint, config: StudyConfig) -> None:
    """The known shoulder reaches the model through its shoulder input: refused without one."""
    wrist = checkpoint if checkpoint.family == WRIST else checkpoint.wrist
    if config.shoulder != "estimate" and (wrist is None or not model_kind(wrist.kind).takes_shoulder):
        kind = "no" if wrist is None else f"a {wrist.kind!r}"
        raise InputError(f"a {config.shoulder} shoulder needs a wrist model that keeps the shoulder separate (kind "
                         f"armvec); this checkpoint has {kind} wrist model: drop --shoulder-{config.shoulder}, or use "
                         "--wrist-kind armvec")


def _run_study(checkpoint, config: StudyConfig, out: Path, model_note: str, show_trials: int,
               progress: bool, profiles: dict, view) -> StudyResult:
    from tqdm import tqdm

    check_shoulder_known(checkpoint, config)
    _check_profiles(profiles, checkpoint, config)
    planner = make_robot(config)
    trials: list[Trial] = []
    played: dict[str, Reaches] = {}
    bar = tqdm(total=config.reaches * len(config.participants), unit="reach", desc="rendezvous", disable=not progress)
    for name in config.participants:
        session = study_reaches(name, config.reaches + config.touches, config.seed, config.session, config.torso)
        predictor = make_predictor(checkpoint, config, participant_body(checkpoint, name))
        trials += run_participant(predictor, planner, session, config, bar, checkpoint, profiles.get(name), view)
        played[name] = session.drop_first(config.touches)
    bar.close()
    summary = summarize(trials)
    shown = [(played[t.participant], t) for t in _examples(trials, show_trials)]
    files = [write_results(summary, trials, config, model_note, out / "results.json"),
             plot_distributions(trials, config, out / "distributions.png")]
    if shown:  # show_trials 0: no trials drawn
        files.append(plot_trial_frames(planner.panda, shown, out / "trials.png"))
    return StudyResult(summary, success_table(summary, config), files, trials)


def _check_profiles(profiles: dict, checkpoint, config: StudyConfig) -> None:
    from imureach.calibration.profile import check_profile

    for name, profile in profiles.items():
        if name not in config.participants:
            raise InputError(f"a profile of {name!r}, who is not in this study ({', '.join(config.participants)}); "
                             "drop it or add them with --participants")
        check_profile(profile, checkpoint, name, where=f"{name}'s profile")
    if profiles and config.touches:
        raise InputError("profiles and touches both calibrate: give --profile or --touches, not both")


def _examples(trials: list[Trial], count: int) -> list[Trial]:
    """The first predictive trial of each participant, then further ones, up to ``count``."""
    predictive = [t for t in trials if t.robot == "predictive"]
    firsts = list({t.participant: t for t in reversed(predictive)}.values())[::-1]
    rest = [t for t in predictive if all(t is not first for first in firsts)]
    return (firsts + rest)[:count]
