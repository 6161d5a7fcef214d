"""The stream says when a reach's motion is over (flag "stopped"): the first rest of both bands after
the hand has moved towards the board, against the simulator's true motion end; again only at a later
rest nearer the board (a pause on the way), never on the way back; reset by a new reach (onset), a
reset or a gap that breaks the history. The rest's logic on its own (``onward_m`` None) reads the
tiny wrist model; where the hand's place along the board's normal counts, the stream's wrist is the
simulator's true one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from imureach.data.schema import IMU_CHANNELS
from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint
from imureach.sim.reaches import Reaches, study_reaches
from imureach.stream.onset import StopConfig, StopDetector
from imureach.stream.predictor import Prediction, PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample

REPLAY = PredictorConfig(onset="none")
ANYWHERE = StopConfig(onward_m=None, away_m=None, return_m=None)  # the first rest after the motion ends each reach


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
        flagged = np.flatnonzero(_stopped(_true_wrist_stream(predictor, reaches.imu[e], reaches.wrist[e])))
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
    replay = StreamingPredictor(tiny_wrist, dataclasses.replace(REPLAY, stop_detector=ANYWHERE))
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
    live = StreamingPredictor(tiny_wrist, PredictorConfig(stop_detector=ANYWHERE))  # onset detection: each its own
    predictions = [live.step(ImuSample(values=v, received_s=k / 60)) for k, v in enumerate(np.concatenate(pieces))]
    onsets = [k for k, p in enumerate(predictions) if "onset" in p.flags]
    stops = [k for k, p in enumerate(predictions) if "stopped" in p.flags]
    assert len(onsets) == 2 and stops
    first_end = rest + end
    assert all(s > onsets[0] for s in stops) and abs(stops[0] - first_end) <= 15
    assert any(s > onsets[1] for s in stops)


def test_no_stop_before_the_first_onset_and_none_from_filled_samples(tiny_wrist: Checkpoint, reaches: Reaches) -> None:
    joined = StreamingPredictor(tiny_wrist, PredictorConfig(stop_detector=ANYWHERE))  # joined mid-reach: no onset
    assert not any(_flags(joined, reaches.imu[0, 40:]))
    # the wrist turning at 0.2 rad/s (11.5 deg/s, not at rest), 3 samples lost, then at rest: the
    # filled samples (0.15, 0.1, 0.05 rad/s) would pass for a rest, but the stop counts real ones only
    gyro = [IMU_CHANNELS.index(f"wrist_gyro_{axis}") for axis in "xyz"]
    rest = reaches.imu[0, 0].copy()
    rest[gyro] = 0.0
    turning = rest.copy()
    turning[gyro[0]] = 0.2
    replay = StreamingPredictor(tiny_wrist, dataclasses.replace(REPLAY, stop_detector=ANYWHERE))
    assert not any(_flags(replay, np.stack([rest] * 5 + [turning] * 10)))
    after = _flags(replay, np.stack([rest] * 6), {0: 3})
    assert after == [False, False, True, True, True, True]


def _stop_run(steps, onward_m=0.05) -> tuple[list[bool], int]:
    detector = StopDetector(StopConfig(still_s=2 / 60, onward_m=onward_m), 60.0)
    flags = [detector.update(bool(quiet), toward) for quiet, toward in steps]
    return flags, detector.stops


NAN = float("nan")
# (quiet, the wrist along the board's normal, m): rest, the motion, a pause at -0.30, on again
PAUSED = [(1, -0.5)] * 2 + [(0, -0.4)] + [(1, -0.30)] * 3 + [(0, -0.27)]


def test_a_later_rest_nearer_the_board_ends_the_reach_again_and_nothing_else_does() -> None:
    flags, stops = _stop_run(PAUSED + [(1, -0.24)] * 3)  # the end's rest 0.06 m nearer the board: the reach ends there
    assert flags == [False] * 4 + [True, True] + [False] * 2 + [True, True] and stops == 2
    for later in (-0.5, -0.30, -0.31, -0.26, None, NAN):  # back to rest, a hold broken, 0.04 nearer, no estimate
        flags, stops = _stop_run(PAUSED + [(1, later)] * 3)
        assert flags == [False] * 4 + [True, True] + [False] * 4 and stops == 1, later
    flags, stops = _stop_run(PAUSED + [(1, -0.24)] * 3, onward_m=None)  # the first rest ends the reach, as before
    assert not any(flags[6:]) and stops == 1
    # each later rest against the last stop, not the first: -0.30, -0.24, then -0.22 is no end
    flags, stops = _stop_run(PAUSED + [(1, -0.24)] * 3 + [(0, -0.23)] + [(1, -0.22)] * 3)
    assert not any(flags[-3:]) and stops == 2
    # a rest is judged on its first samples: one of them not a number, or a drift after them, is no end
    flags, stops = _stop_run(PAUSED + [(1, -0.24), (1, NAN), (1, -0.24)])
    assert not any(flags[6:]) and stops == 1
    flags, stops = _stop_run(PAUSED + [(1, -0.28), (1, -0.29)] + [(1, -0.2)] * 5)
    assert not any(flags[6:]) and stops == 1
    with pytest.raises(InputError, match=r"^stop: onward_m must be a positive distance in metres or None, got 0$"):
        StopConfig(onward_m=0)


def test_a_reach_away_from_the_board_or_back_from_the_last_end_has_none_unless_it_went_on() -> None:
    def first_rest(travel: float, returning: bool = False, **config) -> int:
        detector = StopDetector(StopConfig(still_s=2 / 60, **config), 60.0)
        detector.reset(returning=returning)
        for quiet, y in [(1, -0.3)] * 2 + [(0, -0.3 + travel / 2)] + [(1, -0.3 + travel)] * 3:
            detector.update(bool(quiet), y)
        return detector.stops

    # the way back to a rest pose by the body; a reach to the board estimated without the lean
    assert first_rest(-0.12) == 0 and first_rest(-0.04) == 1 and first_rest(-0.12, away_m=None) == 1
    # begun where the last reach stopped: the way back to a rest pose near the board, unless it went on
    assert first_rest(0.03, returning=True) == 0 and first_rest(0.06, returning=True) == 1
    assert first_rest(0.06, returning=True, onward_m=None) == 0
    detector = StopDetector(StopConfig(still_s=2 / 60), 60.0)
    detector.reset(returning=True)  # where the hand is not known: no end in a way back, as without a wrist
    assert not any(detector.update(bool(q), None) for q, _ in PAUSED) and detector.stops == 0
    with pytest.raises(InputError, match=r"^stop: away_m must be a positive distance in metres or None, got -0.1$"):
        StopConfig(away_m=-0.1)


def _true_wrist_stream(predictor: StreamingPredictor, imu: np.ndarray, wrist: np.ndarray) -> list[Prediction]:
    """The stream's predictions for ``imu`` from a reset, the wrist model's estimate replaced by
    ``wrist`` (m, board frame, per sample)."""
    stub = wrist.astype(np.float32)
    predictor._wrist_of = lambda values: stub[predictor._count]
    predictor.reset()
    return [predictor.step(ImuSample(values=v, received_s=k / 60)) for k, v in enumerate(imu)]


def _stopped(predictions: list[Prediction]) -> list[bool]:
    return ["stopped" in p.flags for p in predictions]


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
        predictions = _true_wrist_stream(predictor, paused_imu, paused_wrist)
        runs = _runs(_stopped(predictions))
        assert len(runs) == 2 and half < runs[0] < half + 15 and runs[1] > half + 15, (e, runs)
        assert [p.stops for p in predictions][runs[0]:runs[1] + 1:runs[1] - runs[0]] == [1, 2]
        policy = CommitPolicy(CommitConfig(stopped_hand="always"))
        goals = [policy.goal(None, None, p.wrist_m, "stopped" in p.flags, p.stops) for p in predictions]
        assert np.linalg.norm(goals[half + 14] - wrist[half]) < 1e-6  # at the pause: the paused hand
        assert np.linalg.norm(goals[-1] - wrist[-1]) < 0.01  # at the end: the hand at the board
        # the way back to rest after the hand-over (the reach backwards): no stop at the rest
        back = _stopped(_true_wrist_stream(predictor, np.concatenate([imu, imu[::-1]]),
                                           np.concatenate([wrist, wrist[::-1]])))
        assert len(_runs(back)) == 1 and _runs(back)[0] < len(imu)


def test_the_way_back_after_a_long_hold_is_a_reach_without_an_end(tiny_wrist: Checkpoint, reaches: Reaches) -> None:
    """A hold at the board of 0.4 s or more re-arms the onset detector, so the way back is a reach of
    its own: it begins where the reach before it stopped, and its rest by the body is no reach's end
    (without the rule it was, and a robot on the stopped hand drove to it); the next reach, from the
    rest, ends as any."""
    rest = 60
    pieces_imu, pieces_wrist = [], []
    for e, back in ((1, True), (2, False)):  # a reach, its way back; then the next reach
        imu, wrist = reaches.imu[e], reaches.wrist[e]
        assert reaches.sample_rate_hz * (2.0 - reaches.motion_end_s[e]) > 0.4 * 60  # the episode holds long enough
        pieces_imu += [np.repeat(imu[:1], rest, axis=0), imu] + ([imu[::-1]] if back else [])
        pieces_wrist += [np.repeat(wrist[:1], rest, axis=0), wrist] + ([wrist[::-1]] if back else [])
    stream_imu, stream_wrist = np.concatenate(pieces_imu), np.concatenate(pieces_wrist)
    assert reaches.wrist[1, 0, 1] - reaches.wrist[1, -1, 1] < -0.1  # the way back's rest lies far from the board
    for stop, flagged_back in ((StopConfig(), False), (StopConfig(return_m=None), False),
                               (StopConfig(away_m=None), False), (ANYWHERE, True)):
        predictor = StreamingPredictor(tiny_wrist, PredictorConfig(stop_detector=stop))
        predictions = _true_wrist_stream(predictor, stream_imu, stream_wrist)
        assert [p.reach for p in predictions][-1] == 2  # the way back: a reach of its own
        stopped_in = {p.reach for p in predictions if "stopped" in p.flags}
        assert stopped_in == ({0, 1, 2} if flagged_back else {0, 2}), stop
    # a short hold and the way back in the same reach, a rest, then a reach from a rest pose near the
    # board (3 cm of travel towards it): it begins far from where the last reach stopped, so it is no
    # way back, and it ends as any
    imu, wrist = reaches.imu[1], reaches.wrist[1]
    end = int(np.ceil(reaches.motion_end_s[1] * reaches.sample_rate_hz)) + 10
    there = np.concatenate([imu[:end], imu[:end][::-1], np.repeat(imu[:1], rest, axis=0)])
    there_wrist = np.concatenate([wrist[:end], wrist[:end][::-1], np.repeat(wrist[:1], rest, axis=0)])
    near = reaches.wrist[2].copy()
    near[:, 1] = -0.075 + 0.03 * (near[:, 1] - near[0, 1]) / (near[-1, 1] - near[0, 1])
    assert np.linalg.norm(near[0] - wrist[end - 1]) > 0.15
    predictions = _true_wrist_stream(StreamingPredictor(tiny_wrist, PredictorConfig()),
                                     np.concatenate([np.repeat(imu[:1], rest, axis=0), there, reaches.imu[2]]),
                                     np.concatenate([np.repeat(wrist[:1], rest, axis=0), there_wrist, near]))
    assert [p.reach for p in predictions][-1] == 1
    assert {p.reach for p in predictions if "stopped" in p.flags} == {0, 1}


def test_a_way_back_the_stream_joined_at_the_board_has_no_end_and_a_long_pause_on_the_way_keeps_it(
        tiny_wrist: Checkpoint, reaches: Reaches) -> None:
    """A stream restarted with the hand held out at the board (a reconnect): the way back's rest lies
    far from the board. A pause on the way long enough to re-arm the onset detector: the rest of
    the way is a reach that begins where the pause stopped, and it ends at the board."""
    imu, wrist = reaches.imu[1], reaches.wrist[1]
    end = int(np.ceil(reaches.motion_end_s[1] * reaches.sample_rate_hz))
    hold = np.repeat(imu[-1:], 60, axis=0)
    joined = np.concatenate([hold, imu[::-1], np.repeat(imu[:1], 60, axis=0)])
    joined_wrist = np.concatenate([np.repeat(wrist[-1:], 60, axis=0), wrist[::-1], np.repeat(wrist[:1], 60, axis=0)])
    for stop, flagged in ((StopConfig(), False), (ANYWHERE, True)):
        predictions = _true_wrist_stream(StreamingPredictor(tiny_wrist, PredictorConfig(stop_detector=stop)),
                                         joined, joined_wrist)
        assert any(p.reach == 0 for p in predictions) and any("stopped" in p.flags for p in predictions) == flagged
    gyro = [k for k, name in enumerate(IMU_CHANNELS) if "_gyro_" in name]
    half = int(np.argmax(wrist[:, 1] >= (wrist[0, 1] + wrist[end, 1]) / 2))
    pause = np.repeat(imu[half:half + 1], 50, axis=0)  # 0.83 s
    pause[:, gyro] = 0.0
    paused = np.concatenate([np.repeat(imu[:1], 60, axis=0), imu[:half], pause, imu[half:]])
    paused_wrist = np.concatenate([np.repeat(wrist[:1], 60, axis=0), wrist[:half],
                                   np.repeat(wrist[half:half + 1], 50, axis=0), wrist[half:]])
    predictions = _true_wrist_stream(StreamingPredictor(tiny_wrist, PredictorConfig()), paused, paused_wrist)
    assert [p.reach for p in predictions][-1] == 1  # the pause re-armed the onset detector
    assert {p.reach for p in predictions if "stopped" in p.flags} == {0, 1}


def test_a_hold_broken_by_a_tremor_while_the_board_s_lean_ramps_in_is_not_a_later_end(
        tiny_armvec: Checkpoint, reaches: Reaches) -> None:
    """The board's lean moves a given shoulder's wrist onto the board's plane while the hand rests,
    by the trunk's lean and a given shoulder's error (here the true arm vector from the reach's start
    shoulder, 8 cm too far from the board): the rest
    is judged on the wrist before it, so a tremor and the same hold again are no second end."""
    gyro = IMU_CHANNELS.index("wrist_gyro_x")
    predictor = StreamingPredictor(tiny_armvec, dataclasses.replace(REPLAY, shoulder_m=(0.0, -0.5, 0.4)))
    lifted = 0
    for e in range(len(reaches)):
        end = int(np.ceil(reaches.motion_end_s[e] * reaches.sample_rate_hz)) + 6
        start = (reaches.shoulder[e, 0] - [0.0, 0.08, 0.0]).astype(np.float32)  # 8 cm too far from the board
        predictor.set_shoulder(start)
        imu, wrist = reaches.imu[e].copy(), start + reaches.wrist[e] - reaches.shoulder[e]
        imu[end, gyro] = 0.5  # a tremor 0.1 s into the hold
        predictions = _true_wrist_stream(predictor, imu, wrist)
        assert len(_runs(_stopped(predictions))) <= 1 and predictions[-1].stops <= 1, e
        if predictions[-1].wrist_m[1] - predictions[end - 3].wrist_m[1] > 0.05:
            lifted += 1  # the lean moved this hold's wrist nearer the board than at its stop by more than onward_m
    assert lifted >= 3
