"""A move seen by the torso band: a trunk turned at a reach's start (its heading, from the band's
gravity and field at rest) ends the stance the hand-overs measured, and the correction goes back to
the profile's until the next hand-over; a stance kept is seldom taken for a move."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imureach.calibration.apply import OnlineCorrection, profile_from_body
from imureach.calibration.online import OnlineConfig, heading_change_deg
from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.sim.reaches import study_reaches
from imureach.stream.predictor import PredictorConfig, StreamingPredictor

GRAVITY = np.array([0.0, 0.0, 9.81])  # m/s^2, what an accelerometer at rest reads, world frame (z up)
FIELD = np.array([0.0, 20.0, -44.0])  # uT, a mid-latitude field: north and down


def _reading(yaw_deg: float, tilt_deg: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """(9,) a band at rest turned ``yaw_deg`` about the vertical after tilting about x and y."""
    to_world = Rotation.from_euler("z", yaw_deg, degrees=True) * Rotation.from_euler("xy", tilt_deg, degrees=True)
    to_band = to_world.inv()
    return np.concatenate([np.zeros(3), to_band.apply(GRAVITY), to_band.apply(FIELD)])


@pytest.mark.parametrize("yaw_deg", [-75.0, -8.0, 0.0, 3.0, 40.0])
def test_the_heading_change_is_the_turn_about_the_vertical_whatever_the_tilt(yaw_deg: float) -> None:
    before = _reading(10.0, (4.0, -3.0))
    after = _reading(10.0 + yaw_deg, (-2.0, 5.0))  # the upright posture differs from reach to reach too
    assert heading_change_deg(before, after) == pytest.approx(yaw_deg, abs=0.5)
    assert heading_change_deg(_reading(20.0), _reading(20.0 + yaw_deg)) == pytest.approx(yaw_deg, abs=1e-6)


def test_a_reading_without_a_heading_is_refused() -> None:
    with pytest.raises(InputError, match="a torso reading must be 9 finite values"):
        heading_change_deg(np.zeros(8), _reading(0.0))
    along = np.concatenate([np.zeros(3), GRAVITY, 3 * GRAVITY])
    with pytest.raises(InputError, match="the field along gravity has no heading"):
        heading_change_deg(_reading(0.0), along)


def test_on_a_simulated_session_a_kept_stance_is_rarely_a_move_and_most_moves_are_seen() -> None:
    reaches = study_reaches("p1", 60, 1, "handover", torso=True)
    blocks = reaches.stance_block()
    rest = reaches.torso[:, :6].mean(axis=1)  # the first 0.1 s, before the motion's onset
    turns = np.abs([heading_change_deg(rest[e - 1], rest[e]) for e in range(1, len(reaches))])
    moved = np.diff(blocks) > 0
    limit = OnlineConfig().new_stance_turn_deg
    assert moved.sum() >= 5 and (turns[~moved] > limit).mean() <= 0.05  # 1 of 53 here
    assert (turns[moved] > limit).mean() >= 0.5


@pytest.fixture()
def armvec(tiny_armvec: Checkpoint, tmp_path: Path) -> Checkpoint:
    copy = load_checkpoint(save_checkpoint(tiny_armvec, tmp_path / "armvec"))
    copy.metrics["touch_slope"] = {"slope": 1.1, "episodes": 42, "hold_frames": 9}
    return copy


@pytest.mark.parametrize("detect", [True, False])
def test_a_turned_trunk_at_a_reach_s_start_ends_the_stance_until_the_next_hand_over(armvec: Checkpoint,
                                                                                   detect: bool) -> None:
    predictor = StreamingPredictor(armvec, PredictorConfig(onset="none"))
    profile = profile_from_body(armvec, "p2", (1.88, 0.335, 0.303), space="shoulder")
    config = OnlineConfig(gate_m=1.0, new_stance_turn_deg=8.0 if detect else None)  # wide: the tiny model is far off
    correction = OnlineCorrection(predictor, armvec, profile, config)
    reaches = study_reaches("p2", 2, 2000, "handover")
    hold, wrist = reaches.imu[0][-9:], reaches.wrist[0][-1]
    assert not correction.reach_started(_reading(0.0))  # no stance measured yet
    assert correction.learn(wrist, hold).accepted
    stance, scale = predictor.shoulder_m.copy(), predictor.arm_scale
    assert not np.allclose(stance, profile.value_m) and scale != pytest.approx(profile.arm_scale)
    assert not correction.reach_started(np.stack([_reading(3.0, (2.0, 1.0)), _reading(4.0)]))  # kept
    assert not correction.reach_started(None)  # a reach without the band tells nothing
    np.testing.assert_array_equal(predictor.shoulder_m, stance)
    turned = correction.reach_started(_reading(25.0))
    assert turned == detect and correction.moves == int(detect)
    if detect:  # back to the profile's shoulder and scale, and the next hand-over begins a stance
        assert np.allclose(predictor.shoulder_m, profile.value_m) and predictor.arm_scale == profile.arm_scale
        assert correction.tracker.value_m is None
    else:
        np.testing.assert_array_equal(predictor.shoulder_m, stance)
    update = correction.learn(wrist, hold)
    assert update.accepted and update.new_stance == detect
    assert np.allclose(predictor.shoulder_m, stance, atol=1e-6)  # the same hand-over measures the same stance


def test_a_bad_turn_limit_is_refused() -> None:
    with pytest.raises(InputError, match="new_stance_turn_deg must be from 0 to 180 deg, or None"):
        OnlineConfig(new_stance_turn_deg=0.0)
