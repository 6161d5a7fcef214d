"""The trunk's lean at a reach's end from the board: exact geometry, its gates, and simulator truth."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.errors import InputError
from imureach.models.armvec.board_lean import BoardLean, BoardLeanConfig, board_point, lean_along_arm
from imureach.sim.reaches import study_reaches

SHOULDER = np.array([0.10, -0.55, 0.30])


def _short_of(point: np.ndarray, lean_m: float) -> np.ndarray:
    """The wrist the given shoulder plus the arm vector gives when the trunk carried the shoulder
    ``lean_m`` towards ``point`` along the reach's line."""
    line = point - SHOULDER
    length = np.linalg.norm(line)
    return SHOULDER + (length - lean_m) / length * line


@pytest.mark.parametrize("lean_m", [0.0, 0.03, 0.12, 0.24])
def test_the_point_is_where_the_line_meets_the_hand_plane(lean_m: float) -> None:
    reached = np.array([-0.2, -0.045, 0.12])  # a wrist 45 mm in front of the board
    point = board_point(SHOULDER, _short_of(reached, lean_m))
    np.testing.assert_allclose(point, reached, atol=1e-12)


def test_a_wrist_beyond_the_plane_comes_back_onto_it_within_its_error() -> None:
    reached = np.array([0.0, -0.045, 0.0])
    np.testing.assert_allclose(board_point(SHOULDER, _short_of(reached, -0.04)), reached, atol=1e-12)
    assert board_point(SHOULDER, _short_of(reached, -0.06)) is None  # 60 mm through the board: no reach's end


@pytest.mark.parametrize("lean_m", [0.0, 0.04, 0.17])
def test_a_known_wrist_shows_the_lean_along_the_arm_s_line(lean_m: float) -> None:
    """A hand-over's wrist: the shoulder at the reach's start plus the arm vector plus a lean along
    the arm's line, and a few millimetres across it (the arm vector's error): the lean comes back,
    and the shoulder it implies is the start's, but for the error across."""
    arm = np.array([-0.25, 0.50, -0.12])  # 0.57 m, out to a lower cell on the reaching side
    direction = arm / np.linalg.norm(arm)
    across = 0.004 * np.cross(direction, [0.0, 0.0, 1.0])
    wrist = SHOULDER + arm + lean_m * direction + across
    lean = lean_along_arm(SHOULDER, wrist, arm, arm_length_m=0.60)
    np.testing.assert_allclose(lean, lean_m * direction, atol=1e-12)
    np.testing.assert_allclose(wrist - arm - lean, SHOULDER + across, atol=1e-12)


def test_the_lean_along_the_arm_is_none_where_the_board_s_lean_adds_none() -> None:
    arm = np.array([0.0, 0.55, 0.0])
    np.testing.assert_allclose(lean_along_arm(SHOULDER, SHOULDER + arm + [0.0, 0.25, 0.0], arm), [0.0, 0.25, 0.0])
    assert not lean_along_arm(SHOULDER, SHOULDER + 0.9 * arm, arm).any()  # short of it: the shoulder stands back
    assert not lean_along_arm(SHOULDER, SHOULDER + arm + [0.0, 0.26, 0.0], arm).any()  # no lean goes so far
    # the arm bent (0.55 m of a 0.70 m arm, below 0.82 of it): no reach that leans ends so
    assert not lean_along_arm(SHOULDER, SHOULDER + arm + [0.0, 0.1, 0.0], arm, arm_length_m=0.70).any()
    sideways = np.array([0.5, 0.08, 0.0])  # held sideways, not into the board
    assert not lean_along_arm(SHOULDER, SHOULDER + 1.1 * sideways, sideways).any()
    assert not lean_along_arm(SHOULDER, SHOULDER, np.zeros(3)).any()  # no arm vector: no line


def test_no_point_where_the_line_is_no_reach_to_the_board() -> None:
    on_board = np.array([0.1, -0.045, 0.1])
    assert board_point(SHOULDER, _short_of(on_board, 0.26)) is None  # beyond the largest lean
    assert board_point(SHOULDER, SHOULDER + np.array([0.02, 0.05, -0.5])) is None  # hanging at rest
    assert board_point(SHOULDER, SHOULDER + np.array([0.5, 0.08, 0.0])) is None  # held sideways
    off_board = np.array([0.6, -0.045, 0.0])  # 0.25 m beyond the board's right edge
    assert board_point(SHOULDER, _short_of(off_board, 0.05)) is None
    assert board_point(SHOULDER, SHOULDER) is None


def test_the_lean_ramps_in_once_the_hand_has_stopped() -> None:
    config = BoardLeanConfig(still_samples=3, ramp_samples=6)
    lean = BoardLean(config=config)
    reached = np.array([0.05, -0.045, -0.1])
    short = _short_of(reached, 0.1)
    moving, still = np.zeros(18), np.zeros(18)
    moving[0] = 1.0  # the wrist band turning at 1 rad/s
    lean.observe(moving)
    np.testing.assert_array_equal(lean.wrist(SHOULDER, short), short)
    weights = []
    for _ in range(12):
        lean.observe(still)
        weights.append(lean.weight())
    np.testing.assert_allclose(weights, [0, 0, 0, 1 / 6, 2 / 6, 3 / 6, 4 / 6, 5 / 6, 1, 1, 1, 1])
    np.testing.assert_allclose(lean.wrist(SHOULDER, short), reached, atol=1e-12)
    lean.observe(moving)  # moving again: nothing added
    np.testing.assert_array_equal(lean.wrist(SHOULDER, short), short)


def test_bad_settings_are_refused() -> None:
    with pytest.raises(InputError, match="^board lean: need hand_depth_m >= 0, max_lean_m > 0"):
        BoardLeanConfig(max_lean_m=0.0)
    with pytest.raises(InputError, match="^board lean: need still_samples >= 0 and ramp_samples >= 1$"):
        BoardLeanConfig(ramp_samples=0)


def test_the_board_finds_the_simulated_trunks_lean_at_the_reach_end() -> None:
    """The true arm vector at a reach's end from the true shoulder at its start misses the wrist by the
    trunk's shift; the board's point takes out its share along the line (what remains: the shift's
    scatter off the line, the hand's depth and sway)."""
    reaches = study_reaches("p2", 60, 2000, "handover")  # the tallest participant: the largest leans
    start, end = reaches.shoulder[:, 0], reaches.shoulder[:, -1]
    wrist = reaches.wrist[:, -1]
    short = start + (wrist - end)
    points = [board_point(s, w) for s, w in zip(start, short)]
    assert sum(p is None for p in points) <= 1
    board = np.array([w if p is None else p for p, w in zip(points, short)])
    without = 1000 * np.linalg.norm(short - wrist, axis=1)
    with_board = 1000 * np.linalg.norm(board - wrist, axis=1)
    assert np.percentile(without, 90) > 60  # the lean matters: far cells lean several cm
    assert np.median(with_board) < 25 and np.median(with_board) < 0.7 * np.median(without)
    assert np.percentile(with_board, 90) < 0.6 * np.percentile(without, 90)


def test_one_samples_rest_is_the_quiet_mask_of_the_device_fit() -> None:
    from imureach.features.device import quiet_mask

    lean = BoardLean()
    rng = np.random.default_rng(0)
    for values in rng.normal(0.0, 0.12, (500, 18)).astype(np.float32):  # about the 10 deg/s threshold
        before = lean.still
        lean.observe(values)
        assert (lean.still == before + 1) == bool(quiet_mask(values[None])[0])
