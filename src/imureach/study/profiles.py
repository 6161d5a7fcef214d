"""Study profiles: how much data and training each run of the reproduction gets."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from imureach.features.sets import FEATURE_SETS
from imureach.sim.config import ProtocolConfig, SimulatorConfig
from imureach.train.curriculum import CurriculumConfig
from imureach.train.target import TargetTrainConfig
from imureach.train.wrist import WristTrainConfig


@dataclass(frozen=True)
class StudyProfile:
    name: str
    simulator: SimulatorConfig
    wrist_train: WristTrainConfig
    target_train: TargetTrainConfig
    feature_sets: tuple[str, ...] = tuple(FEATURE_SETS)
    windows: tuple[int, ...] = (10, 20, 30, 40, 50, 60, 80)  # Fig. 7
    window: int = 60  # H of every other target run

    def with_seed(self, seed: int) -> "StudyProfile":
        return dataclasses.replace(
            self,
            wrist_train=dataclasses.replace(self.wrist_train, seed=seed),
            target_train=dataclasses.replace(self.target_train, seed=seed),
        )


def quick() -> StudyProfile:
    """Every table row and figure, on a small dataset with few epochs: minutes on 2 cores."""
    return StudyProfile(
        name="quick",
        simulator=SimulatorConfig(protocol=ProtocolConfig(train_per_cell=6, test_per_cell=2, train_sessions=3,
                                                          test_sessions=1)),
        wrist_train=WristTrainConfig(epochs=8, curriculum=CurriculumConfig(block=30, threshold_mm=90.0,
                                                                            max_epochs_per_stage=3)),
        target_train=TargetTrainConfig(epochs=8, window_stride=4, val_stride=4,
                                       curriculum=CurriculumConfig(block=31, threshold_mm=250.0, max_epochs_per_stage=4)),
        windows=(10, 30, 60),
    )


def tiny() -> StudyProfile:
    """Every table row and figure of ``quick`` on the least data that fills them: about a minute
    on 2 cores, for the test suite and a first look (its numbers mean little)."""
    return StudyProfile(
        name="tiny",
        simulator=SimulatorConfig(protocol=ProtocolConfig(train_per_cell=2, test_per_cell=1, train_sessions=2,
                                                          test_sessions=1)),
        wrist_train=WristTrainConfig(epochs=2, curriculum=CurriculumConfig(block=60, threshold_mm=250.0,
                                                                            max_epochs_per_stage=1)),
        target_train=TargetTrainConfig(epochs=2, window_stride=8, val_stride=8,
                                       curriculum=CurriculumConfig(block=61, threshold_mm=400.0, max_epochs_per_stage=1)),
        windows=(10, 30),
    )


def full() -> StudyProfile:
    """The paper's protocol: the default dataset (840 / 336 reaches) and the default training."""
    return StudyProfile(name="full", simulator=SimulatorConfig(), wrist_train=WristTrainConfig(),
                        target_train=TargetTrainConfig())


PROFILES = {"tiny": tiny, "quick": quick, "full": full}
