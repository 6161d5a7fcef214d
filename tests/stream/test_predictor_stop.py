"""The stream says when a reach's motion is over (flag "stopped"): the first rest of both bands after
the hand has moved, against the simulator's true motion end; once per reach, reset by a new reach
(onset), a reset or a gap that breaks the history."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.data.schema import IMU_CHANNELS
from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint
from imureach.sim.reaches import Reaches, study_reaches
from imureach.stream.onset import StopConfig, StopDetector
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample

REPLAY = PredictorConfig(onset="none")


@pytest.fixture(scope="module")
def reaches() -> Reaches:
    return study_reaches("p2", 40, 2000, "handover")


def _flags(predictor: StreamingPredictor, imu: np.ndarray, lost: dict[int, int] | None = None) -> list[bool]:
    lost = lost or {}
    return ["stopped" in predictor.step(ImuSample(values=v, received_s=k / 60, lost_before=lost.get(k, 0))).flags
            for k, v in enumerate(imu)]


def test_the_detector_stops_once_after_the_motion_and_not_again_in_that_reach() -> None:
    detector = StopDetector(StopConfig(still_s=2 / 60), 60.0)
    quiet = [1, 1, 1, 0, 0, 1, 1, 1, 0, 1, 1, 1]  # rest, the motion, the end's rest, moving again, rest
    assert [detector.update(bool(q)) for q in quiet] == [False] * 6 + [True, True] + [False] * 4
    detector.reset()
    assert [detector.update(bool(q)) for q in (0, 1, 1)] == [False, False, True]
    with pytest.raises(InputError, match=r"^stop: still_s must be a positive number of seconds, got 0$"):
        StopConfig(still_s=0)
    assert StopDetector(StopConfig(), 60.0).still_samples == 3 and StopDetector(StopConfig(), 100.0).still_samples == 5


def test_the_stopped_flag_comes_at_the_true_motion_end(tiny_wrist: Checkpoint, reaches: Reaches) -> None:
    predictor = StreamingPredictor(tiny_wrist, REPLAY)
    lags = []
    for e in range(len(reaches)):
        predictor.reset()
        flagged = np.flatnonzero(_flags(predictor, reaches.imu[e]))
        assert flagged.size and (np.diff(flagged) == 1).all()  # one run of samples: once per reach
        lags.append(flagged[0] / reaches.sample_rate_hz - reaches.motion_end_s[e])
    lags = np.array(lags)
    # the gyroscopes fall below the rest threshold as the motion's last, slowest part ends
    assert lags.min() >= -0.25 and lags.max() <= 0.05
    assert np.mean(np.abs(lags) <= 0.05) >= 0.9


def test_a_new_reach_a_reset_or_a_broken_history_starts_the_stop_again(tiny_wrist: Checkpoint,
                                                                       reaches: Reaches) -> None:
    imu = reaches.imu[0]
    end = int(np.ceil(reaches.motion_end_s[0] * reaches.sample_rate_hz))
    replay = StreamingPredictor(tiny_wrist, REPLAY)
    assert any(_flags(replay, imu))
    replay.reset()
    assert any(_flags(replay, imu))  # a reset: the next reach stops again
    replay.reset()
    moving = _flags(replay, imu[:end - 16])  # the motion, not over (the flag comes at most 0.25 s before its end)
    # then 10 samples lost, more than are filled, and the hold: whether the reach ended in the gap is not known
    held = _flags(replay, imu[end + 10:], {0: 10})
    assert not any(moving) and not any(held)
    rest = 60
    pieces = []
    for e in (0, 1):
        pieces += [np.repeat(reaches.imu[e, :1], rest, axis=0), reaches.imu[e]]
    live = StreamingPredictor(tiny_wrist, PredictorConfig())  # onset detection: each reach its own stop
    predictions = [live.step(ImuSample(values=v, received_s=k / 60)) for k, v in enumerate(np.concatenate(pieces))]
    onsets = [k for k, p in enumerate(predictions) if "onset" in p.flags]
    stops = [k for k, p in enumerate(predictions) if "stopped" in p.flags]
    assert len(onsets) == 2 and stops
    first_end = rest + end
    assert all(s > onsets[0] for s in stops) and abs(stops[0] - first_end) <= 15
    assert any(s > onsets[1] for s in stops)


def test_no_stop_before_the_first_onset_and_none_from_filled_samples(tiny_wrist: Checkpoint, reaches: Reaches) -> None:
    joined = StreamingPredictor(tiny_wrist, PredictorConfig())  # joined mid-reach: no onset, so no reach to end
    assert not any(_flags(joined, reaches.imu[0, 40:]))
    # the wrist turning at 0.2 rad/s (11.5 deg/s, not at rest), 3 samples lost, then at rest: the
    # filled samples (0.15, 0.1, 0.05 rad/s) would pass for a rest, but the stop counts real ones only
    gyro = [IMU_CHANNELS.index(f"wrist_gyro_{axis}") for axis in "xyz"]
    rest = reaches.imu[0, 0].copy()
    rest[gyro] = 0.0
    turning = rest.copy()
    turning[gyro[0]] = 0.2
    replay = StreamingPredictor(tiny_wrist, REPLAY)
    assert not any(_flags(replay, np.stack([rest] * 5 + [turning] * 10)))
    after = _flags(replay, np.stack([rest] * 6), {0: 3})
    assert after == [False, False, True, True, True, True]


def test_a_later_rest_nearer_the_board_ends_the_reach_again_and_nothing_else_does() -> None:
    def run(steps, onward_m=0.05) -> tuple[list[bool], int]:
        detector = StopDetector(StopConfig(still_s=2 / 60, onward_m=onward_m), 60.0)
        flags = [detector.update(bool(quiet), toward) for quiet, toward in steps]
        return flags, detector.stops

    # (quiet, the wrist along the board's normal, m): rest, the motion, a pause at -0.30, on again
    start = [(1, -0.5)] * 2 + [(0, -0.4)] + [(1, -0.30)] * 3 + [(0, -0.27)]
    flags, stops = run(start + [(1, -0.24)] * 3)  # the end's rest 0.06 m nearer the board: the reach ends there
    assert flags == [False] * 4 + [True, True] + [False] * 2 + [True, True] and stops == 2
    for later in (-0.5, -0.30, -0.31, -0.26, None):  # back to rest, a hold broken, 0.04 nearer, no estimate
        flags, stops = run(start + [(1, later)] * 3)
        assert flags == [False] * 4 + [True, True] + [False] * 4 and stops == 1, later
    flags, stops = run(start + [(1, -0.24)] * 3, onward_m=None)  # the first rest ends the reach, as before
    assert not any(flags[6:]) and stops == 1
    flags, _ = run(start[:4] + [(1, float("nan"))] + start[5:] + [(1, -0.24)] * 3)  # the stop's place unknown
    assert not any(flags[6:])
    with pytest.raises(InputError, match=r"^stop: onward_m must be a positive distance in metres or None, got 0$"):
        StopConfig(onward_m=0)


def _true_wrist_flags(predictor: StreamingPredictor, imu: np.ndarray, wrist: np.ndarray) -> list[bool]:
    """The stream's flags for ``imu``, the wrist model's estimate replaced by ``wrist``."""
    stub = wrist.astype(np.float32)
    predictor._wrist_of = lambda values: stub[predictor._count]
    predictor.reset()
    return _flags(predictor, imu)


def _runs(flags: list[bool]) -> list[int]:
    """The first sample of each run of flagged samples."""
    return [k for k, f in enumerate(flags) if f and (k == 0 or not flags[k - 1])]


def test_a_pause_on_the_way_is_not_where_the_reach_ends(tiny_wrist: Checkpoint, reaches: Reaches) -> None:
    from imureach.robot.commit import CommitConfig, CommitPolicy

    gyro = [k for k, name in enumerate(IMU_CHANNELS) if "_gyro_" in name]
    predictor = StreamingPredictor(tiny_wrist, REPLAY)
    for e in range(4):
        imu, wrist = reaches.imu[e], reaches.wrist[e]
        end = int(np.ceil(reaches.motion_end_s[e] * reaches.sample_rate_hz))
        # the hand holds still for 0.25 s where it has come half of its way towards the board
        half = int(np.argmax(wrist[:, 1] >= (wrist[0, 1] + wrist[end, 1]) / 2))
        pause = np.repeat(imu[half:half + 1], 15, axis=0)
        pause[:, gyro] = 0.0
        paused_imu = np.concatenate([imu[:half], pause, imu[half:]])
        paused_wrist = np.concatenate([wrist[:half], np.repeat(wrist[half:half + 1], 15, axis=0), wrist[half:]])
        flags = _true_wrist_flags(predictor, paused_imu, paused_wrist)
        runs = _runs(flags)
        assert len(runs) == 2 and half < runs[0] < half + 15 and runs[1] > half + 15, (e, runs)
        policy = CommitPolicy(CommitConfig(stopped_hand="always"))
        goals = [policy.goal(None, None, w, f) for w, f in zip(paused_wrist, flags)]
        assert np.linalg.norm(goals[half + 14] - wrist[half]) < 1e-6  # at the pause: the paused hand
        assert np.linalg.norm(goals[-1] - wrist[-1]) < 0.01  # at the end: the hand at the board
        # the way back to rest after the hand-over (the reach backwards): no stop at the rest
        back = _true_wrist_flags(predictor, np.concatenate([imu, imu[::-1]]), np.concatenate([wrist, wrist[::-1]]))
        assert len(_runs(back)) == 1 and _runs(back)[0] < len(imu)
