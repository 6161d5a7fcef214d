"""Acting on a target's distribution: the commit policy's goals and hysteresis, a message's
distribution read defensively, and the live robot on version-2 messages, on version-1 messages
(an older stream: driven to ``target_m`` as before) and on damaged distributions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from imureach.errors import InputError
from imureach.robot.commit import CommitConfig, CommitPolicy, Distribution, from_message
from imureach.robot.live import LiveConfig, LiveRobot
from imureach.robot.panda import Panda
from imureach.robot.planner import RendezvousPlanner
from imureach.stream.wire import PREDICTION_TOPIC
from tests.robot.test_live_fuzz import fed
from tests.stream.hostile import GOOD, MEGABYTE_TARGET, deep_list
from tests.stream.test_listen_fuzz import free_port

POINT = np.array([0.0, -0.04, 0.0])
MEANS = np.array([[0.1, -0.045, 0.1], [-0.1, -0.045, 0.0], [0.0, -0.045, -0.1]])


def spread(*probs: float) -> Distribution:
    return Distribution(("E3", "B2", "D1"), np.array(probs), MEANS)


def test_the_robot_drives_to_the_point_while_spread_and_commits_with_hysteresis() -> None:
    policy = CommitPolicy(CommitConfig(commit_p=0.8, release_p=0.5))
    np.testing.assert_array_equal(policy.goal(POINT, spread(0.5, 0.3, 0.2)), POINT)
    assert policy.committed is None
    np.testing.assert_array_equal(policy.goal(POINT, spread(0.85, 0.1, 0.05)), MEANS[0])
    assert policy.committed == "E3"
    np.testing.assert_array_equal(policy.goal(POINT, spread(0.6, 0.3, 0.1)), MEANS[0])  # still above release_p
    np.testing.assert_array_equal(policy.goal(POINT, spread(0.1, 0.85, 0.05)), MEANS[1])  # another cell: switch
    assert policy.committed == "B2"
    np.testing.assert_array_equal(policy.goal(POINT, spread(0.3, 0.45, 0.25)), POINT)  # below release_p
    assert policy.committed is None
    policy.goal(POINT, spread(0.9, 0.05, 0.05))
    policy.reset()
    assert policy.committed is None
    np.testing.assert_array_equal(policy.goal(POINT, None), POINT)  # no distribution: the target


@pytest.mark.parametrize("commit_p, release_p", [(0.5, 0.5), (1.2, 0.5), (0.8, 0.0), ("0.8", 0.5)])
def test_bad_thresholds_are_refused(commit_p, release_p) -> None:
    with pytest.raises(InputError) as error:
        CommitConfig(commit_p=commit_p, release_p=release_p)
    assert str(error.value).startswith("commit_p and release_p must satisfy 0 < release_p < commit_p <= 1, got ")


GOOD_DISTRIBUTION = {"cells": ["E3", "B2"], "p": [0.9, 0.05], "mean_m": [[0.1, -0.045, 0.1], [-0.1, -0.045, 0.0]],
                     "sd_m": [[0.02, 0.01, 0.02], [0.02, 0.01, 0.02]]}


@pytest.mark.parametrize("change", [
    {"cells": ["E3"]},  # lengths differ
    {"p": [0.9, 0.2]},  # sums above 1
    {"p": [1.5, -0.5]},
    {"p": [0.9, float("nan")]},
    {"p": [0.9, "0.05"]},
    {"p": [True, 0.05]},
    {"cells": ["E3", "E3"]},
    {"cells": ["E3", 7]},
    {"cells": ["E3", "x" * 100]},
    {"mean_m": [[0.1, -0.045, 0.1], [0.0, 0.0]]},
    {"mean_m": [[0.1, -0.045, 0.1], [0.0, float("inf"), 0.0]]},
    {"cells": ["A0"] * 100, "p": [0.01] * 100, "mean_m": [[0.0, 0.0, 0.0]] * 100},  # more cells than a board's message
    {"cells": [], "p": [], "mean_m": []},
    {"mean_m": None},
])
def test_a_damaged_distribution_is_not_read(change: dict) -> None:
    assert from_message({"target_distribution": {**GOOD_DISTRIBUTION, **change}}) is None


def test_a_good_distribution_is_read_and_a_missing_one_is_none() -> None:
    read = from_message({"target_distribution": GOOD_DISTRIBUTION})
    assert read.cells == ("E3", "B2")
    np.testing.assert_array_equal(read.probs, [0.9, 0.05])
    np.testing.assert_array_equal(read.means_m, GOOD_DISTRIBUTION["mean_m"])
    assert from_message(GOOD) is None  # version 1: no such field
    assert from_message({"target_distribution": [1, 2]}) is None


@pytest.fixture()
def robot():
    robot = LiveRobot(RendezvousPlanner(Panda()), LiveConfig(sub=f"tcp://127.0.0.1:{free_port()}"))
    yield robot
    robot.close()


def _parts(message: dict) -> list[bytes]:
    return [PREDICTION_TOPIC, json.dumps(message).encode()]


def test_a_version_1_stream_drives_the_robot_to_its_targets_as_before(robot: LiveRobot) -> None:
    fed(robot, [_parts(GOOD)])
    assert GOOD["schema"] == "imureach.prediction/1" and "target_distribution" not in GOOD
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(GOOD["target_m"])))
    assert robot.accepted["committed"] is None and robot.counters["distributions_ignored"] == 0


def test_a_version_2_stream_commits_to_a_confident_cell_and_a_damaged_distribution_falls_back(
        robot: LiveRobot) -> None:
    v2 = {**GOOD, "schema": "imureach.prediction/2", "target_distribution": GOOD_DISTRIBUTION,
          "target_sd_m": [0.03, 0.01, 0.03]}
    fed(robot, [_parts(v2)])
    committed = np.array(GOOD_DISTRIBUTION["mean_m"][0])
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(committed))
    assert robot.accepted["committed"] == "E3"
    spread_out = {**v2, "target_distribution": {**GOOD_DISTRIBUTION, "p": [0.45, 0.4]}, "flags": ["onset"]}
    fed(robot, [_parts(spread_out)])  # a new reach, the posterior spread: the point of least expected distance
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(GOOD["target_m"])))
    assert robot.accepted["committed"] is None
    damaged = {**v2, "target_distribution": {**GOOD_DISTRIBUTION, "p": [2.0, 0.05]}}
    fed(robot, [_parts(damaged)])
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(GOOD["target_m"])))
    assert robot.counters["distributions_ignored"] == 1 and robot.counters["malformed"] == 0


def test_the_commands_refuse_bad_thresholds_in_one_line(tmp_path, capsys) -> None:
    from imureach.cli import main

    for command in (["robot", "--duration", "0.1"], ["rendezvous", "--model", str(tmp_path), "--out",
                                                      str(tmp_path / "out")]):
        assert main([*command, "--commit-p", "0.4", "--release-p", "0.5"]) == 2
        assert capsys.readouterr().err == ("imureach: error: commit_p and release_p must satisfy 0 < release_p < "
                                           "commit_p <= 1, got commit_p=0.4, release_p=0.5\n")


def test_once_the_hand_has_stopped_the_goal_is_the_mean_of_its_wrist_estimates_until_the_next_reach() -> None:
    policy = CommitPolicy()
    wrists = np.array([[0.05, -0.05, 0.02], [0.07, -0.04, 0.00], [0.06, -0.06, 0.01]])
    assert policy.goal(None) is None  # nothing predicted, the hand moving: nowhere yet
    np.testing.assert_array_equal(policy.goal(POINT, spread(0.9, 0.05, 0.05), wrists[0]), MEANS[0])  # moving: the cell
    for k in range(3):
        np.testing.assert_allclose(policy.goal(POINT, spread(0.9, 0.05, 0.05), wrists[k], stopped=True),
                                   wrists[:k + 1].mean(axis=0))
        assert policy.at_stop
    # the flag gone (a tremor, the hand-over's end) or no target at all: the stopped hand's place stays
    np.testing.assert_allclose(policy.goal(POINT, spread(0.1, 0.85, 0.05), wrists[0]), wrists.mean(axis=0))
    np.testing.assert_allclose(policy.goal(None, None, None), wrists.mean(axis=0))
    policy.reset()
    assert not policy.at_stop and policy.committed is None
    np.testing.assert_array_equal(policy.goal(POINT, spread(0.5, 0.3, 0.2), wrists[0]), POINT)  # a new reach


def test_a_later_stop_in_the_same_reach_moves_the_goal_to_the_hand_there() -> None:
    """The stream counts a reach's stops (imureach.stream.onset.StopDetector: a later one where the
    hand paused on its way and rested again nearer the board): the goal is the hand's place at the
    latest, also where the messages between were lost, and only once that stop gives a wrist."""
    pause, end = np.array([0.0, -0.25, 0.1]), np.array([0.05, -0.05, 0.12])
    policy = CommitPolicy(CommitConfig(stopped_hand="always"))
    for _ in range(3):
        np.testing.assert_allclose(policy.goal(POINT, None, pause, True, 1), pause)
    np.testing.assert_allclose(policy.goal(POINT, None, pause + 0.1), pause)  # on again: the pause's place meanwhile
    np.testing.assert_allclose(policy.goal(POINT, None, None, True, 2), pause)  # the new stop, no wrist yet: kept
    np.testing.assert_allclose(policy.goal(POINT, None, end, True, 2), end)  # the pause's wrists left out
    np.testing.assert_allclose(policy.goal(POINT, None, end + [0.0, 0.0, 0.02], True, 2), end + [0.0, 0.0, 0.01])
    assert policy.at_stop
    lost = CommitPolicy(CommitConfig(stopped_hand="always"))  # the moving messages between lost
    lost.goal(POINT, None, pause, True, 1)
    np.testing.assert_allclose(lost.goal(POINT, None, end, True, 2), end)
    older = CommitPolicy(CommitConfig(stopped_hand="always"))  # a version-2 stream, no count: one mean
    older.goal(POINT, None, pause, True)
    np.testing.assert_allclose(older.goal(POINT, None, end, True), (pause + end) / 2)


def test_the_live_robot_follows_a_later_stop_of_the_same_reach(robot: LiveRobot) -> None:
    v3 = {**GOOD, "schema": "imureach.prediction/3", "target_distribution": GOOD_DISTRIBUTION}
    pause = {**v3, "flags": ["stopped"], "wrist_m": [0.1, -0.25, 0.05], "stops": 1}
    end = {**pause, "wrist_m": [0.12, -0.06, 0.05], "stops": 2}
    fed(robot, [_parts(pause), _parts(pause)])  # the moving messages between lost
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(pause["wrist_m"])))
    fed(robot, [_parts({**end, "wrist_m": "far"}), _parts({**end, "stops": True})])  # no wrist; a damaged count
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(pause["wrist_m"])))
    assert robot.counters["malformed"] == 1
    fed(robot, [_parts(end)])
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(end["wrist_m"])))
    assert robot.accepted["at_stop"]


def test_by_default_only_a_distribution_gives_way_to_the_stopped_hand() -> None:
    wrist = np.array([0.05, -0.05, 0.02])
    point_target = CommitPolicy()  # LSTM-Pos's target reads the wrist estimates itself: kept
    np.testing.assert_array_equal(point_target.goal(POINT, None, wrist, stopped=True), POINT)
    assert not point_target.at_stop
    always = CommitPolicy(CommitConfig(stopped_hand="always"))
    np.testing.assert_array_equal(always.goal(POINT, None, wrist, stopped=True), wrist)
    always.reset()
    np.testing.assert_array_equal(always.goal(None, None, wrist, stopped=True), wrist)  # no target needed
    off = CommitPolicy(CommitConfig(stopped_hand="off"))
    np.testing.assert_array_equal(off.goal(POINT, spread(0.5, 0.3, 0.2), wrist, stopped=True), POINT)
    assert not off.at_stop
    no_wrist = CommitPolicy(CommitConfig(stopped_hand="always"))  # a plain LSTM has no wrist model
    np.testing.assert_array_equal(no_wrist.goal(POINT, None, None, stopped=True), POINT)
    assert not no_wrist.at_stop
    with pytest.raises(InputError, match=r"^stopped_hand must be one of distribution, always, off, got True$"):
        CommitConfig(stopped_hand=True)


def test_the_live_robot_drives_to_the_stopped_hand_and_reads_its_wrist_only_when_sane() -> None:
    robot = LiveRobot(RendezvousPlanner(Panda()), LiveConfig(sub=f"tcp://127.0.0.1:{free_port()}",
                                                             commit=CommitConfig(stopped_hand="always")))
    try:
        _drive_to_the_stopped_hand(robot)
    finally:
        robot.close()


def test_by_default_the_live_robot_gives_a_distribution_way_to_the_stopped_hand(robot: LiveRobot) -> None:
    v2 = {**GOOD, "schema": "imureach.prediction/2", "target_distribution": GOOD_DISTRIBUTION, "flags": ["stopped"],
          "wrist_m": [0.12, -0.06, 0.05]}
    fed(robot, [_parts({**v2, "target_distribution": None})])  # a point target: kept
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(GOOD["target_m"])))
    fed(robot, [_parts(v2)])
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(v2["wrist_m"])))
    assert robot.accepted["at_stop"]


def _drive_to_the_stopped_hand(robot: LiveRobot) -> None:
    stopped = {**GOOD, "flags": ["stopped"], "wrist_m": [0.12, -0.06, 0.05]}
    fed(robot, [_parts({**GOOD, "wrist_m": [0.3, -0.1, 0.2]})])  # moving: its wrist is not read
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(GOOD["target_m"])))
    assert not robot.accepted["at_stop"]
    fed(robot, [_parts(stopped), _parts({**stopped, "wrist_m": [0.14, -0.04, 0.03]})])
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array([0.13, -0.05, 0.04])))
    assert robot.accepted["at_stop"]
    fed(robot, [_parts({**stopped, "flags": ["onset"]})])  # a new reach: its target again
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(GOOD["target_m"])))
    assert not robot.accepted["at_stop"]
    hostile = ([1e9, 0.0, 0.0], [0.1, "0.2", 0.0], None, [float("nan")] * 3, [10**400, 0, 0], deep_list(100),
               MEGABYTE_TARGET, {"x": 0.1}, [True, 0.0, 0.0])
    for wrist in hostile:  # not a sane place: not read
        fed(robot, [_parts({**stopped, "wrist_m": wrist})])
        np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(GOOD["target_m"])))
        assert not robot.accepted["at_stop"]
    fed(robot, [_parts({**stopped, "target_m": None})])  # a wrist model alone: the stopped hand is enough
    np.testing.assert_allclose(robot.planner.goal_m, robot.planner.rendezvous_point(np.array(stopped["wrist_m"])))
    assert robot.counters["malformed"] == 0


def test_both_commands_take_the_stopped_hand_rule_off_on_request() -> None:
    from imureach.cli import build_parser
    from imureach.cli.robot import _commit_config

    parser = build_parser()
    for command in (["robot"], ["rendezvous"]):
        assert _commit_config(parser.parse_args(command)).stopped_hand == "distribution"
        for mode in ("always", "off"):
            assert _commit_config(parser.parse_args([*command, "--stopped-hand", mode])).stopped_hand == mode


def test_a_reach_whose_onset_the_robot_did_not_see_starts_afresh() -> None:
    """A stream without onsets (``--onset none``: a reset per episode, its reach time back to 0) or an
    onset message lost: the stopped hand of the reach before does not hold the robot."""
    always = LiveRobot(RendezvousPlanner(Panda()), LiveConfig(sub=f"tcp://127.0.0.1:{free_port()}",
                                                              commit=CommitConfig(stopped_hand="always")))
    try:
        stopped = {**GOOD, "flags": ["stopped"], "wrist_m": [0.12, -0.06, 0.05], "reach_s": 1.5}
        fed(always, [_parts(stopped)])
        assert always.accepted["at_stop"]
        fed(always, [_parts({**GOOD, "reach_s": 0.0})])  # the next episode: its time starts again
        np.testing.assert_allclose(always.planner.goal_m, always.planner.rendezvous_point(np.array(GOOD["target_m"])))
        assert not always.accepted["at_stop"] and always.counters["unflagged_reaches"] == 1
        fed(always, [_parts({**stopped, "reach": 1})])  # a new reach number, its onset lost: afresh too
        fed(always, [_parts({**stopped, "reach": 1, "wrist_m": [0.14, -0.04, 0.03]})])
        mean = np.array([0.13, -0.05, 0.04])  # this reach's two wrists alone
        np.testing.assert_allclose(always.planner.goal_m, always.planner.rendezvous_point(mean))
        assert always.counters["unflagged_reaches"] == 2 and always.counters["onsets"] == 0
    finally:
        always.close()


def test_the_log_reports_the_cell_and_the_stop_only_with_the_goal_the_planner_took(robot: LiveRobot) -> None:
    v2 = {**GOOD, "schema": "imureach.prediction/2", "target_distribution": GOOD_DISTRIBUTION}
    stopped = {**v2, "flags": ["stopped"], "wrist_m": [0.12, -0.06, 0.05]}
    fed(robot, [_parts(v2)])
    assert robot.accepted["committed"] == "E3" and not robot.accepted["at_stop"]
    accept = robot.planner.set_target
    robot.planner.set_target = lambda target: False  # the planner refuses the stopped hand's place
    fed(robot, [_parts(stopped)])
    assert robot.accepted["committed"] == "E3" and not robot.accepted["at_stop"]  # still what it took
    assert robot.counters["targets_refused"] == 1
    robot.planner.set_target = accept
    fed(robot, [_parts(stopped)])
    assert robot.accepted["committed"] is None and robot.accepted["at_stop"]  # the hand's place, no cell's
    np.testing.assert_allclose(robot.accepted["target_m"], [0.12, -0.06, 0.05])
