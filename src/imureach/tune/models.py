"""What can be tuned, keyed by model name: its search space, training config and training call."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from optuna.distributions import BaseDistribution

from imureach.data.dataset import Dataset
from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint
from imureach.models.target import space as target_space
from imureach.models.wrist import space as wrist_space
from imureach.train.loop import EpochHook, TrainConfig
from imureach.train.profiles import training_profile
from imureach.train.target import TargetTrainConfig, train_target
from imureach.train.wrist import WristTrainConfig, train_wrist


@dataclass(frozen=True)
class Tunable:
    name: str
    space: dict[str, BaseDistribution]
    default: dict[str, Any]  # the default configuration as a point of ``space``
    train_params: tuple[str, ...]  # the names in ``space`` that belong to the training config
    model_config: Callable[[dict[str, Any], str], Any]  # (params, feature_set) -> model config
    train_class: type[TrainConfig]
    # (dataset, wrist checkpoint or None, model config, train config, epoch hook or None) -> checkpoint
    train: Callable[[Dataset, Checkpoint | None, Any, Any, EpochHook | None], Checkpoint]
    trial_train: TrainConfig  # a trial's training: the quick profile's, minutes per study on 2 cores

    def configs(self, params: dict[str, Any], feature_set: str, base: TrainConfig) -> tuple[Any, TrainConfig]:
        """The model and training configs of one point of the space."""
        model = self.model_config(params, feature_set)
        return model, dataclasses.replace(base, **{name: params[name] for name in self.train_params})


def _train_wrist(dataset, _wrist, model_config, train_config, on_epoch_end) -> Checkpoint:
    return train_wrist(dataset, model_config, train_config, progress=False, on_epoch_end=on_epoch_end)


def _train_target(dataset, wrist, model_config, train_config, on_epoch_end) -> Checkpoint:
    return train_target(dataset, wrist, model_config, train_config, progress=False, on_epoch_end=on_epoch_end)


TUNABLES: dict[str, Tunable] = {
    "wrist": Tunable("wrist", wrist_space.SPACE, wrist_space.DEFAULT, wrist_space.TRAIN_PARAMS,
                     wrist_space.model_config, WristTrainConfig, _train_wrist,
                     training_profile("quick").wrist),
    "target": Tunable("target", target_space.SPACE, target_space.DEFAULT, target_space.TRAIN_PARAMS,
                      target_space.model_config, TargetTrainConfig, _train_target,
                      training_profile("quick").target),
}


def tunable(name: str) -> Tunable:
    if name not in TUNABLES:
        raise InputError(f"tune: unknown model {name!r}; choose from {sorted(TUNABLES)}")
    return TUNABLES[name]
