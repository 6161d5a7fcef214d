"""The rendezvous study's logic against simulator truth, its statistics, and the command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imureach.cli import main
from imureach.robot.panda import Panda
from imureach.robot.planner import RendezvousPlanner, RobotState
from imureach.robot.report import wilson
from imureach.robot.study import Streamed, StudyConfig, goals_for, run_trial
from imureach.robot.trials import PAPER_SUCCESS
from imureach.sim.config import PAPER_PARTICIPANTS
from imureach.sim.reaches import Reaches, study_reaches

RATE_HZ = 60.0


@pytest.fixture(scope="module")
def reaches():
    return study_reaches("p2", 4, seed=2000)


def test_wilson_interval_at_the_edges() -> None:
    z2 = 1.959964**2
    assert wilson(0, 10) == pytest.approx((0.0, z2 / (10 + z2)))
    assert wilson(10, 10) == pytest.approx((10 / (10 + z2), 1.0))
    low, high = wilson(14, 15)
    assert low < 14 / 15 < high and high < 1


def test_the_papers_participants_are_the_ones_simulated() -> None:
    # the study refuses names by the paper's table, the simulator by its participants: one list
    assert list(PAPER_SUCCESS) == list(PAPER_PARTICIPANTS)


def test_the_reactive_robot_gets_nothing_before_the_hand_stops(reaches) -> None:
    wrists = reaches.wrist[0]
    targets = np.full_like(wrists, np.nan)
    goals = goals_for("reactive", targets, wrists, float(reaches.motion_end_s[0]), 60.0, 200)
    first = next(k for k, g in enumerate(goals) if g is not None)
    assert first == int(np.ceil(reaches.motion_end_s[0] * 60))
    predictive = goals_for("predictive", targets, wrists, float(reaches.motion_end_s[0]), 60.0, 200)
    assert all(g is None for g in predictive)


def test_perfect_predictions_succeed_and_save_waiting_time(reaches) -> None:
    """Oracle inputs: the true final wrist as every prediction from 1 s on, the true wrist as
    the estimate. Both robots reach the hand; the predictive one waits less wherever the hand is
    still moving when the first prediction comes (with H = 60, a reach ending before 1 s is met
    sooner by the reactive robot)."""
    config = StudyConfig(reaches=4)
    assert (reaches.motion_end_s > 1.05).sum() >= 2
    planner = RendezvousPlanner(Panda(), config.planner)
    for e in range(len(reaches)):
        wrists = reaches.wrist[e]
        targets = np.full_like(wrists, np.nan)
        targets[60:] = wrists[-1]
        predictive = run_trial(planner, "predictive", reaches, e, Streamed.of(targets, wrists), config)
        reactive = run_trial(planner, "reactive", reaches, e, Streamed.of(targets, wrists), config)
        assert predictive.success and reactive.success
        # never nearer than the hand-over offset allows, within the criterion by the window's end
        assert 1000 * config.planner.handover_offset_m - 1 <= predictive.final_mm <= config.success_mm
        if reaches.motion_end_s[e] > 1.05:
            assert predictive.wait_s < reactive.wait_s
        assert predictive.start_s == pytest.approx(60 / 60.0)
        assert predictive.target_error_mm == pytest.approx(0.0, abs=1e-6)
        assert reactive.target_error_mm is None


def _drifting_reach(samples: int = 120, motion_end_s: float = 1.0) -> Reaches:
    """One synthetic reach whose wrist moves 10 mm along x every sample, all episode long."""
    wrist = np.zeros((1, samples, 3))
    wrist[0, :, 0] = 0.01 * np.arange(samples)
    return Reaches("p1", RATE_HZ, np.zeros((1, samples, 18), np.float32), wrist, np.zeros_like(wrist),
                   np.zeros_like(wrist), np.array([motion_end_s]), np.array(["A1"]))


class _HandOnWrist:
    """A stand-in planner whose hand is on the true wrist at the end of every cycle: the state
    after cycle k, at (k + 1) / rate, has the hand on wrist sample k + 1 (held after the episode)."""

    def __init__(self, wrist: np.ndarray) -> None:
        self.wrist = wrist

    def reset(self) -> None:
        self.cycles = 0

    def set_target(self, goal: np.ndarray) -> bool:
        return True

    def step(self) -> RobotState:
        self.cycles += 1
        still = np.zeros(7)
        return RobotState(self.cycles / RATE_HZ, still, still, still,
                          self.wrist[min(self.cycles, len(self.wrist) - 1)], None)


def test_the_target_error_counts_only_the_predictions_the_robot_was_sent() -> None:
    reaches = _drifting_reach()
    config = StudyConfig(window_s=0.5)  # the trial ends after 90 cycles, 30 samples before the episode
    targets = np.full((120, 3), np.nan)
    targets[60:90] = reaches.wrist[0, -1]
    targets[90:] = reaches.wrist[0, -1] + [0.5, 0.0, 0.0]  # after the trial: never sent
    planner = _HandOnWrist(reaches.wrist[0])
    predictive = run_trial(planner, "predictive", reaches, 0, Streamed.of(targets, reaches.wrist[0]), config)
    reactive = run_trial(planner, "reactive", reaches, 0, Streamed.of(targets, reaches.wrist[0]), config)
    assert len(predictive.tcp_m) == 90
    assert predictive.target_error_mm == pytest.approx(0.0, abs=1e-9)
    assert reactive.target_error_mm is None


def test_a_hand_on_the_wrist_at_each_cycle_scores_zero_distance() -> None:
    """The robot's state after cycle k is compared with the wrist at the same time, (k + 1) / rate:
    a hand that is on the wrist at every cycle is 0 mm from it throughout (one sample off, 10 mm)."""
    reaches = _drifting_reach()
    targets = np.full((120, 3), np.nan)
    for window_s in (0.5, 2.0):  # the trial ends before the episode, or after it with the wrist held
        trial = run_trial(_HandOnWrist(reaches.wrist[0]), "predictive", reaches, 0,
                          Streamed.of(targets, reaches.wrist[0]), StudyConfig(window_s=window_s))
        assert trial.final_mm == pytest.approx(0.0, abs=1e-9) and trial.closest_mm == pytest.approx(0.0, abs=1e-9)
        assert trial.success and trial.wait_s == pytest.approx(0.0, abs=1e-9)


def test_rendezvous_command_prints_the_table_and_writes_the_figures(saved_target_dir: Path, tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "study"
    assert main(["rendezvous", "--model", str(saved_target_dir), "--reaches", "2", "--participants", "p1,p3",
                 "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "p1 (trained)" in printed and "p3 (unseen)" in printed and "93.3 %" in printed and "86.6 %" in printed
    document = json.loads((out / "results.json").read_text())
    assert len(document["trials"]) == 2 * 2 * 2  # reaches x participants x robots
    for name, entry in document["summary"].items():
        mine = [t for t in document["trials"] if t["participant"] == name and t["robot"] == "predictive"]
        assert entry["predictive"]["successes"] == sum(t["success"] for t in mine)
        assert all((t["wait_s"] is not None) == t["success"] for t in mine)
    for figure in ("distributions.png", "trials.png"):
        assert (out / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_rendezvous_refuses_an_unknown_participant(saved_target_dir: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture) -> None:
    assert main(["rendezvous", "--model", str(saved_target_dir), "--participants", "p9", "--out", str(tmp_path)]) == 2
    assert "unknown participant 'p9': use one of ['p1', 'p2', 'p3']" in capsys.readouterr().err


def test_a_study_asked_to_draw_no_trials_writes_its_results_and_no_trial_figure(saved_target_dir: Path,
                                                                                tmp_path: Path) -> None:
    from imureach.models.checkpoint import load_checkpoint
    from imureach.robot.rendezvous import run_study

    result = run_study(load_checkpoint(saved_target_dir), StudyConfig(reaches=1, participants=("p1",)),
                       tmp_path / "out", "tiny", show_trials=0, progress=False)
    assert sorted(f.name for f in result.files) == ["distributions.png", "results.json"]
    assert not (tmp_path / "out" / "trials.png").exists() and len(result.trials) == 2


def test_the_predictive_robot_aims_at_the_stopped_hand_from_the_streams_stop(tiny_target, reaches) -> None:
    """Through the real predictor, the rule on for a point target: before the stream's "stopped" the
    goals are the targets; from it, the running mean of the streamed wrist estimates since; by default
    (a point target keeps its own) and with the rule off, the targets all through."""
    from imureach.robot.commit import CommitConfig
    from imureach.robot.study import stream_predictions
    from imureach.stream.predictor import PredictorConfig, StreamingPredictor
    from imureach.stream.sample import ImuSample

    predictor = StreamingPredictor(tiny_target, PredictorConfig(onset="none"))
    imu = reaches.imu[0]
    streamed = stream_predictions(predictor, imu, RATE_HZ, CommitConfig(stopped_hand="always"))
    predictor.reset()
    flags = ["stopped" in predictor.step(ImuSample(values=v, received_s=k / RATE_HZ)).flags for k, v in enumerate(imu)]
    stop = flags.index(True)
    assert stop >= predictor.window  # this reach stops after the first target
    np.testing.assert_array_equal(streamed.aims[:stop], streamed.targets[:stop])
    for k in range(stop, len(imu)):
        np.testing.assert_allclose(streamed.aims[k], streamed.wrists[stop:k + 1].mean(axis=0), atol=1e-6)
    for config in (CommitConfig(), CommitConfig(stopped_hand="off")):
        plain = stream_predictions(predictor, imu, RATE_HZ, config)
        np.testing.assert_array_equal(plain.aims, plain.targets)
        np.testing.assert_array_equal(plain.targets, streamed.targets)
