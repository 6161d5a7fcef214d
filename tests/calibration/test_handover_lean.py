"""A hand-over without the torso band: a wrist beyond the stance's shoulder plus the arm vector,
along the arm's line, is the trunk's lean at that reach's end (the board's lean model), so the
shoulder the hand-over implies is where the reach began, and a lean is no move."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imureach.calibration.apply import OnlineCorrection, profile_from_body
from imureach.calibration.fit import held_estimate
from imureach.calibration.online import OnlineConfig
from imureach.models.armvec.board_lean import BoardLeanConfig
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.sim.reaches import study_reaches
from imureach.stream.predictor import PredictorConfig, StreamingPredictor

LEAN_M = 0.10  # farther than new_stance_m (0.09): taken for a move where the lean is not seen


@pytest.fixture()
def armvec(tiny_armvec: Checkpoint, tmp_path: Path) -> Checkpoint:
    copy = load_checkpoint(save_checkpoint(tiny_armvec, tmp_path / "armvec"))
    copy.metrics["touch_slope"] = {"slope": 1.1, "episodes": 42, "hold_frames": 9}
    return copy


@pytest.mark.parametrize("lean_along_arm, trunk_lean", [(True, True), (False, True), (True, False)])
def test_a_hand_over_s_lean_along_the_arm_leaves_the_stance_s_shoulder(armvec: Checkpoint, lean_along_arm: bool,
                                                                        trunk_lean: bool) -> None:
    """Read off the stance's shoulder, not the profile's; not where the stream adds no board's lean
    (trunk_lean off: its estimates keep the given shoulder through the reach), nor with the option off."""
    # the tiny model's arm vectors fall short of the arm (0.72 of it at the most on these reaches): the
    # board's lean's extension gate lowered, so that the longest is extended as a reach that leans is
    config = PredictorConfig(onset="none", trunk_lean=trunk_lean, board_lean=BoardLeanConfig(min_extension=0.6))
    predictor = StreamingPredictor(armvec, config)
    profile = profile_from_body(armvec, "p2", (1.88, 0.335, 0.303), space="shoulder")
    correction = OnlineCorrection(predictor, armvec, profile, OnlineConfig(gate_m=1.0, lean_along_arm=lean_along_arm))
    reaches = study_reaches("p2", 6, 2000, "handover")
    # the arm vector the hand-overs are read with: the tracker's scale (the profile's and the touch slope)
    holds = [imu[-9:] for imu in reaches.imu]
    arms = [held_estimate(predictor, "shoulder", hold, predictor.sample_rate_hz)
            * correction.tracker.scale / predictor.arm_scale for hold in holds]
    longest = int(np.argmax([np.linalg.norm(arm) for arm in arms]))
    hold, arm = holds[longest], arms[longest]
    assert np.linalg.norm(arm) / correction.tracker.scale >= 0.6 * predictor._model_arm_m  # extended
    direction = arm / np.linalg.norm(arm)
    assert direction[1] >= BoardLeanConfig().min_into_board  # pointing into the board
    # the stance's shoulder, 12 cm off the profile's across the arm's line and 3 cm back along it (a
    # stance of its own; short of the profile's reach, no lean): a lean read off the profile's
    # shoulder would come out 3 cm short
    across = np.cross(direction, [0.0, 0.0, 1.0])
    stance = np.asarray(profile.value_m) + 0.12 * across / np.linalg.norm(across) - 0.03 * direction
    first = correction.learn(stance + arm, hold)
    assert first.accepted and first.new_stance
    np.testing.assert_allclose(correction.tracker.value_m, stance, atol=1e-5)
    leaned = correction.learn(stance + arm + LEAN_M * direction, hold)  # the trunk carried the shoulder 10 cm on
    assert leaned.accepted
    if lean_along_arm and trunk_lean:
        assert not leaned.new_stance
        np.testing.assert_allclose(correction.tracker.value_m, stance, atol=1e-5)
        np.testing.assert_allclose(predictor.shoulder_m, stance, atol=1e-5)
    else:  # the lean taken for where the shoulder stands: a move, the stance's shoulder 10 cm off
        assert leaned.new_stance
        np.testing.assert_allclose(correction.tracker.value_m, stance + LEAN_M * direction, atol=1e-5)
