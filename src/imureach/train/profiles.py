"""Named training profiles: how the wrist MLP and the target model train, looked up by name.

The demo, the study (``imureach reproduce``), the rendezvous study's default models and tuning
all take their training from here, so a profile means the same thing in each of them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from imureach.errors import InputError
from imureach.train.curriculum import CurriculumConfig
from imureach.train.recurrent import RecurrentTrainConfig
from imureach.train.target import TargetTrainConfig
from imureach.train.wrist import WristTrainConfig


@dataclass(frozen=True)
class TrainingProfile:
    name: str
    wrist: WristTrainConfig
    target: TargetTrainConfig
    # the stateful target models (kinds recurrent and posterior)
    recurrent: RecurrentTrainConfig = RecurrentTrainConfig()

    def with_seed(self, seed: int) -> "TrainingProfile":
        """The same training from another seed (initial weights, batch order)."""
        return replace(self, wrist=replace(self.wrist, seed=seed), target=replace(self.target, seed=seed),
                       recurrent=replace(self.recurrent, seed=seed))

    def with_patience(self, epochs: int) -> "TrainingProfile":
        """The same training stopped early, once ``epochs`` epochs bring no better held-out error
        (TrainConfig.patience): the weights kept are the full run's wherever no later epoch beats them."""
        return replace(self, wrist=replace(self.wrist, patience=epochs), target=replace(self.target, patience=epochs),
                       recurrent=replace(self.recurrent, patience=epochs))


# The least training that runs every stage of the curriculum: seconds on the smallest
# campaigns, for the test suite and a first look (its errors mean little).
TINY = TrainingProfile(
    name="tiny",
    wrist=WristTrainConfig(epochs=2, curriculum=CurriculumConfig(block=60, threshold_mm=250.0,
                                                                 max_epochs_per_stage=1)),
    target=TargetTrainConfig(epochs=2, window_stride=8, val_stride=8,
                             curriculum=CurriculumConfig(block=61, threshold_mm=400.0,
                                                         max_epochs_per_stage=1)),
    recurrent=RecurrentTrainConfig(epochs=2),
)

# Few epochs, coarse curriculum blocks and every 4th training window: minutes on 2 cores for the
# demo's full campaign, and for each of the quick study's many runs and tuning's trials.
QUICK = TrainingProfile(
    name="quick",
    wrist=WristTrainConfig(epochs=8, curriculum=CurriculumConfig(block=30, threshold_mm=90.0,
                                                                 max_epochs_per_stage=3)),
    target=TargetTrainConfig(epochs=8, window_stride=4, val_stride=4,
                             curriculum=CurriculumConfig(block=31, threshold_mm=250.0,
                                                         max_epochs_per_stage=4)),
    # a third of the default's epochs: about a minute on 2 cores (the held-out error still falls
    # slowly at epoch 20, 108 mm against 156 after the first)
    recurrent=RecurrentTrainConfig(epochs=20),
)

# The default training of each model (the paper's protocol).
FULL = TrainingProfile(name="full", wrist=WristTrainConfig(), target=TargetTrainConfig())

PROFILES: dict[str, TrainingProfile] = {profile.name: profile for profile in (TINY, QUICK, FULL)}


def training_profile(name: str) -> TrainingProfile:
    """The profile called ``name``, or an InputError naming the choices."""
    if name not in PROFILES:
        raise InputError(f"unknown training profile {name!r}; choose from {', '.join(PROFILES)}")
    return PROFILES[name]
