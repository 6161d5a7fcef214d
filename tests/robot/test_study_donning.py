"""A study session over several donnings: the predictor learns each donning's mount afresh."""

from __future__ import annotations

import numpy as np

from imureach.features.device import quiet_mask
from imureach.models.checkpoint import Checkpoint
from imureach.robot.study import StudyConfig, run_participant
from imureach.sim.reaches import study_reaches
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from tests.robot.test_study import _HandOnWrist


def _still_hand() -> _HandOnWrist:
    """A stand-in planner whose hand stays at the board's origin."""
    return _HandOnWrist(np.zeros((1, 3)))


class _Spy(StreamingPredictor):
    """The predictor, noting the reach at which it was told of a new donning and its mount then."""

    def new_donning(self) -> None:
        self.told.append((self.streamed, self._mount.statistic.poses))
        super().new_donning()

    def step(self, sample):
        self.streamed += sample.seq == 0  # each reach streams from its sample 0
        return super().step(sample)


def test_each_donning_of_a_shuffled_session_learns_its_own_mount(tiny_mount_target: Checkpoint) -> None:
    reaches = study_reaches("p1", 50, seed=5, session="shuffled")  # two rounds of 42 cells: two donnings
    assert reaches.donning is not None and len(np.unique(reaches.donning)) == 2
    first_of_second = int(np.argmax(reaches.donning != reaches.donning[0]))
    predictor = _Spy(tiny_mount_target, PredictorConfig(onset="none"))
    predictor.told, predictor.streamed = [], 0
    run_participant(predictor, _still_hand(), reaches, StudyConfig())
    # told once, before the second donning's first reach streams, when the first donning's poses were in
    quiet = [int(quiet_mask(episode).sum()) for episode in reaches.imu]
    assert predictor.told == [(first_of_second, sum(quiet[:first_of_second]))]
    assert predictor._mount.statistic.poses == sum(quiet[first_of_second:])  # the second donning's alone


def test_a_band_other_than_the_trained_one_is_said_and_read_by_the_nominal_mount(
        tiny_mount_target: Checkpoint, caplog) -> None:
    """The tiny model's device is the small campaign's band; the study's reaches wear another one:
    their readings at rest do not agree on a mount through the wrong band's errors."""
    reaches = study_reaches("p1", 30, seed=5, session="handover")
    predictor = StreamingPredictor(tiny_mount_target, PredictorConfig(onset="none"))
    with caplog.at_level("WARNING", logger="imureach.stream.predictor"):
        run_participant(predictor, _still_hand(), reaches, StudyConfig())
    assert not predictor.mount.fitted and predictor.counters["mount_refused"] >= 10
    told = [r.getMessage() for r in caplog.records if "do not agree on one mount" in r.getMessage()]
    assert len(told) == 1 and "a band other than the one the model was trained with" in told[0]
