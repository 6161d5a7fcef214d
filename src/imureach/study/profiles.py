"""Study profiles: how much data each run of the reproduction gets, and which named training."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from imureach.errors import InputError
from imureach.features.sets import FEATURE_SETS
from imureach.sim.campaigns import campaign
from imureach.sim.config import SimulatorConfig
from imureach.train.default_models import WRIST_KINDS
from imureach.train.profiles import TrainingProfile, training_profile


@dataclass(frozen=True)
class StudyProfile:
    name: str
    simulator: SimulatorConfig
    training: TrainingProfile  # a profile of imureach.train.profiles
    feature_sets: tuple[str, ...] = tuple(FEATURE_SETS)
    windows: tuple[int, ...] = (10, 20, 30, 40, 50, 60, 80)  # Fig. 7
    window: int = 60  # H of every other target run
    seeds: tuple[int, ...] = (0, 1, 2)  # every run is repeated per seed: Table 1's t-intervals need 3 or more
    wrist_kind: str = "wrist"  # the wrist model Tables 2-4 stand on: the paper's MLP, or "armvec"
    # the dataset carries the sternum band: the armvec model is trained with it too, and the
    # targets on armvec stand on that one (imureach.study.jobs)
    torso: bool = False

    def with_seed(self, seed: int) -> "StudyProfile":
        return dataclasses.replace(self, training=self.training.with_seed(seed))

    def __post_init__(self) -> None:
        if self.wrist_kind not in WRIST_KINDS:
            raise InputError(f"--wrist-kind is {self.wrist_kind!r}; choose from {', '.join(WRIST_KINDS)}")

    def with_wrist_kind(self, kind: str) -> "StudyProfile":
        """The same study with the target models and baselines on the wrist model ``kind``."""
        return dataclasses.replace(self, wrist_kind=kind)

    def with_torso(self, present: bool = True) -> "StudyProfile":
        """The same study on data with (or without) the sternum band; the simulated campaign wears it."""
        torso = dataclasses.replace(self.simulator.torso, enabled=present)
        return dataclasses.replace(self, torso=present, simulator=dataclasses.replace(self.simulator, torso=torso))

    def with_wrist_threshold(self, rule: str, fraction: float | None = None) -> "StudyProfile":
        """The same study with the wrist curriculum's threshold rule (imureach.train.curriculum)."""
        curriculum = self.training.wrist.curriculum
        curriculum = dataclasses.replace(curriculum, threshold_rule=rule,
                                         threshold_fraction=fraction or curriculum.threshold_fraction)
        wrist = dataclasses.replace(self.training.wrist, curriculum=curriculum)
        return dataclasses.replace(self, training=dataclasses.replace(self.training, wrist=wrist))


def quick() -> StudyProfile:
    """Every table row and figure, on a small dataset with the quick training: minutes on 2 cores."""
    return StudyProfile(
        name="quick",
        simulator=campaign("quick"),
        training=training_profile("quick"),
        windows=(10, 30, 60),
    )


def tiny() -> StudyProfile:
    """Every table row and figure of ``quick`` on the least data that fills them: about a minute
    on 2 cores, for the test suite and a first look (its numbers mean little)."""
    return StudyProfile(
        name="tiny",
        simulator=campaign("tiny"),
        training=training_profile("tiny"),
        windows=(10, 30),
        seeds=(0,),  # a smoke run: one seed keeps the test suite fast (no intervals)
    )


def full() -> StudyProfile:
    """The paper's protocol: the default dataset (840 / 336 reaches) and the default training."""
    return StudyProfile(name="full", simulator=campaign("full"), training=training_profile("full"))


PROFILES = {"tiny": tiny, "quick": quick, "full": full}
