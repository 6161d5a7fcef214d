"""A stream with a given shoulder and no torso band adds the board's lean once the hand has stopped:
with a perfect arm vector, its wrist at the reach's end is nearer the truth than the shoulder plus
the arm vector; while the hand moves, and without a given shoulder or with trunk_lean off, nothing
changes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from imureach.models.armvec.board_lean import board_point
from imureach.models.checkpoint import Checkpoint
from imureach.sim.reaches import Reaches, study_reaches
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample

REPLAY = PredictorConfig(onset="none")


@pytest.fixture(scope="module")
def reaches() -> Reaches:
    return study_reaches("p2", 12, 2000, "handover")


def _true_arm_stream(predictor: StreamingPredictor, reaches: Reaches, e: int) -> tuple[np.ndarray, np.ndarray]:
    """The stream's wrists for reach ``e``, the wrist model's estimate replaced by the true shoulder
    at the reach's start plus the true arm vector (sample by sample; given as the shoulder too, where
    the predictor has one given), and that estimate."""
    arm = reaches.wrist[e] - reaches.shoulder[e]
    start = reaches.shoulder[e, 0].astype(np.float32)
    if predictor.config.shoulder_m is not None:
        predictor.set_shoulder(start)
    stub = (start + arm).astype(np.float32)
    predictor._wrist_of = lambda values: stub[predictor._count]
    predictor.reset()
    wrists = np.array([predictor.step(ImuSample(values=v, received_s=k / 60)).wrist_m
                       for k, v in enumerate(reaches.imu[e])])
    return wrists, stub


def test_the_wrist_at_the_reach_end_moves_onto_the_board(tiny_armvec: Checkpoint, reaches: Reaches) -> None:
    predictor = StreamingPredictor(tiny_armvec, dataclasses.replace(REPLAY, shoulder_m=(0.0, -0.5, 0.4)))
    moved, errors, short = [], [], []
    for e in range(len(reaches)):
        wrists, plain = _true_arm_stream(predictor, reaches, e)
        end = int(np.ceil(reaches.motion_end_s[e] * reaches.sample_rate_hz))
        np.testing.assert_array_equal(wrists[:end // 2], plain[:end // 2])  # at rest, then on its way: untouched
        moved.append(bool(np.abs(wrists[-1] - plain[-1]).max() > 1e-6))
        if moved[-1]:  # onto the hand's plane, on the line from the reach's shoulder
            np.testing.assert_allclose(wrists[-1, 1], -0.045, atol=1e-5)
            line = plain[-1] - reaches.shoulder[e, 0]
            along = wrists[-1] - reaches.shoulder[e, 0]
            np.testing.assert_allclose(np.cross(line, along) / np.linalg.norm(line), 0.0, atol=1e-5)
        if predictor._board_lean.weight() == 1.0:  # fully ramped in: the board's point itself
            expected = board_point(reaches.shoulder[e, 0], plain[-1], arm_length_m=predictor._arm_length_m())
            np.testing.assert_allclose(wrists[-1], plain[-1] if expected is None else expected, atol=1e-5)
        errors.append(np.linalg.norm(wrists[-1] - reaches.wrist[e, -1]))
        short.append(np.linalg.norm(plain[-1] - reaches.wrist[e, -1]))
    moved, errors, short = np.array(moved), np.array(errors), np.array(short)
    assert moved.sum() >= len(reaches) // 2  # the extended arms' ends
    # at the last sample (a hold may be as short as 0.15 s: the lean still ramping in on some)
    assert errors[moved].mean() < 0.7 * short[moved].mean() and errors.mean() < 0.75 * short.mean()


def test_nothing_is_added_without_a_given_shoulder_or_with_the_lean_off(tiny_armvec: Checkpoint,
                                                                        reaches: Reaches) -> None:
    off = StreamingPredictor(tiny_armvec, dataclasses.replace(REPLAY, shoulder_m=(0.0, -0.5, 0.4), trunk_lean=False))
    wrists, plain = _true_arm_stream(off, reaches, 0)
    np.testing.assert_array_equal(wrists, plain)
    own = StreamingPredictor(tiny_armvec, REPLAY)  # the model's own shoulder: the stub's wrist as it is
    wrists, plain = _true_arm_stream(own, reaches, 0)
    np.testing.assert_array_equal(wrists, plain)


def test_an_offset_moves_the_line_and_the_wrist_still_ends_on_the_plane(tiny_armvec: Checkpoint,
                                                                          reaches: Reaches) -> None:
    predictor = StreamingPredictor(tiny_armvec, dataclasses.replace(REPLAY, shoulder_m=(0.0, -0.5, 0.4)))
    offset = np.array([0.0, 0.02, 0.03], np.float32)  # added to every output: the plane is the board frame's
    predictor.set_offset(offset)
    ends = 0
    for e in range(len(reaches)):
        wrists, plain = _true_arm_stream(predictor, reaches, e)
        if predictor._board_lean.weight() < 1.0 or np.abs(wrists[-1] - plain[-1] - offset).max() < 1e-6:
            continue
        ends += 1
        start = reaches.shoulder[e, 0] + offset
        expected = board_point(start, plain[-1] + offset, arm_length_m=predictor._arm_length_m())
        np.testing.assert_allclose(wrists[-1], expected, atol=1e-5)  # the board frame's plane, from the shifted line
    assert ends >= len(reaches) // 2


def test_going_back_to_the_own_shoulder_holds_its_next_rest(tiny_armvec: Checkpoint, reaches: Reaches) -> None:
    predictor = StreamingPredictor(tiny_armvec, dataclasses.replace(REPLAY, hold_shoulder=True))
    predictor.reset()
    for k, values in enumerate(reaches.imu[0][:20]):
        predictor.step(ImuSample(values=values, received_s=k / 60))
    assert predictor._rest_shoulder.mean_m is not None
    predictor.set_shoulder((0.0, -0.5, 0.4))
    predictor.set_shoulder(None)  # a stance dropped mid-stream: the old rest is not this one's
    assert predictor._rest_shoulder.mean_m is None
