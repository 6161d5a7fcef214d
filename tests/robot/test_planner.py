"""The Panda model and the rendezvous planner: limits, workspace, malformed and jumping goals."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.robot.panda import Q_MAX, Q_MIN, Panda, PandaMount
from imureach.robot.planner import PlannerConfig, RendezvousPlanner

RATE = 60.0


@pytest.fixture(scope="module")
def panda() -> Panda:
    return Panda()


def test_datasheet_position_limits_match_the_bundled_urdf(panda: Panda) -> None:
    np.testing.assert_allclose(panda.model.qlim, np.stack([Q_MIN, Q_MAX]), atol=1e-4)


def test_the_kinematics_caches_cleared_at_exit_are_roboticstoolbox_caches() -> None:
    from roboticstoolbox.robot.BaseRobot import BaseRobot

    from imureach.robot.panda import _RTB_CACHES

    assert all(hasattr(getattr(BaseRobot, name, None), "cache_clear") for name in _RTB_CACHES)


def test_inverse_kinematics_round_trips_over_the_goal_box(panda: Panda) -> None:
    box = PlannerConfig().workspace.goals
    rng = np.random.default_rng(0)
    np.testing.assert_allclose(panda.tcp(panda.home_q), PandaMount().home_tcp_m, atol=1e-4)
    for point in rng.uniform(box.low, box.high, (40, 3)):
        q = panda.ik(point, panda.home_q)
        assert q is not None and np.all(q >= Q_MIN) and np.all(q <= Q_MAX)
        assert np.linalg.norm(panda.tcp(q) - point) < 1e-3


def test_a_goal_is_reached_at_rest_offset_towards_the_palm(panda: Panda) -> None:
    planner = RendezvousPlanner(panda, PlannerConfig(handover_offset_m=0.03))
    target = np.array([0.2, -0.05, 0.1])
    assert planner.set_target(target)
    for _ in range(int(3 * RATE)):
        state = planner.step()
    np.testing.assert_allclose(state.tcp_m, target + [0.0, 0.03, 0.0], atol=1e-3)
    assert np.abs(state.dq).max() < 1e-9


def test_goals_are_clamped_into_the_goal_box(panda: Panda) -> None:
    planner = RendezvousPlanner(panda)
    box = planner.config.workspace.goals
    np.testing.assert_allclose(planner.rendezvous_point(np.array([2.0, -1.0, 0.0])), [box.high[0], box.low[1], 0.0])


@pytest.mark.parametrize("bad", [None, [np.nan, 0, 0], [0, 0], "0,0,0", [1e9, 0, 0], [[0, 0, 0]], {"x": 1},
                                 [0, float("inf"), 0]])
def test_a_malformed_prediction_keeps_the_last_good_goal(panda: Panda, bad) -> None:
    planner = RendezvousPlanner(panda)
    assert planner.set_target([0.1, -0.05, 0.0])
    goal = planner.goal_m.copy()
    assert not planner.set_target(bad)
    np.testing.assert_array_equal(planner.goal_m, goal)
    assert planner.counters["ignored"] == 1


def _random_goal(rng: np.random.Generator):
    """Predictions that jump anywhere, often outside the workspace, and are sometimes malformed."""
    kind = rng.integers(6)
    if kind == 0:
        return [np.nan, 0.0, 0.0]
    if kind == 1:
        return None
    return rng.uniform([-1.0, -0.8, -0.9], [1.0, 0.6, 0.9])


@pytest.mark.parametrize("speed_scale", [0.3, 1.0])
def test_jumping_and_malformed_predictions_never_break_a_limit(panda: Panda, speed_scale: float) -> None:
    config = PlannerConfig(speed_scale=speed_scale)
    planner = RendezvousPlanner(panda, config)
    velocity, acceleration, jerk = config.limits
    safe = config.workspace.safe
    rng = np.random.default_rng(1)
    states = []
    for cycle in range(1500):
        if rng.random() < 0.3:
            planner.set_target(_random_goal(rng))
        states.append(planner.step())
    q = np.array([s.q for s in states])
    dq = np.array([s.dq for s in states])
    ddq = np.array([s.ddq for s in states])
    tcp = np.array([s.tcp_m for s in states])
    assert np.all(q >= Q_MIN) and np.all(q <= Q_MAX)
    assert np.all(np.abs(dq) <= velocity * (1 + 1e-6))
    assert np.all(np.abs(ddq) <= acceleration * (1 + 1e-6))
    assert np.all(np.abs(np.diff(ddq, axis=0)) * RATE <= jerk * (1 + 1e-6))
    assert np.all(safe.contains(tcp))
    # the joints move only as their velocities say (the samples are one trajectory, not jumps)
    np.testing.assert_allclose(np.diff(q, axis=0), (dq[1:] + dq[:-1]) / 2 / RATE, atol=2e-3)
    assert planner.counters["goals"] > 50 and planner.counters["ignored"] > 10
    assert np.ptp(tcp, axis=0).min() > 0.2  # it did go places


def test_a_slower_robot_takes_longer(panda: Panda) -> None:
    def cycles_to_arrive(scale: float) -> int:
        planner = RendezvousPlanner(panda, PlannerConfig(speed_scale=scale))
        planner.set_target([0.3, -0.1, 0.25])
        for k in range(1000):
            state = planner.step()
            if np.linalg.norm(state.tcp_m - planner.goal_m) < 1e-3:
                return k
        return 1000

    fast, slow = cycles_to_arrive(1.0), cycles_to_arrive(0.25)
    assert slow > 2 * fast


def test_config_errors_name_the_fix() -> None:
    with pytest.raises(ValueError,
                       match=r"speed_scale must be in \(0, 1\] \(a fraction of the Panda's limits\), got 1.5"):
        PlannerConfig(speed_scale=1.5)
    with pytest.raises(ValueError, match=r"robot base y = -0.2 m: the robot stands across the board from the person"):
        PandaMount(base_m=(0.0, -0.2, 0.0))


def test_retargeting_at_rest_to_nearly_the_same_goal_is_harmless(panda: Panda) -> None:
    """A hand that has stopped gives predictions that differ by round-off; at rest on the goal the
    trajectory generator must not be handed a degenerate problem."""
    planner = RendezvousPlanner(panda)
    target = np.array([-0.1, -0.05, 0.2])
    planner.set_target(target)
    for _ in range(int(3 * RATE)):
        planner.step()
    rng = np.random.default_rng(3)
    for scale in (1e-15, 1e-12, 1e-9, 1e-6):
        for _ in range(20):
            assert planner.set_target(target + rng.normal(0.0, scale, 3))
            state = planner.step()
    np.testing.assert_allclose(state.tcp_m, planner.rendezvous_point(target), atol=1e-3)
