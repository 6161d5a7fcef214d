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
