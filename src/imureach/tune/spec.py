"""What a study tunes, stored in the study itself so every worker, on any machine, trains alike."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import optuna

from imureach.config import from_dict, to_dict
from imureach.errors import InputError
from imureach.train.loop import TrainConfig
from imureach.tune.models import Tunable, tunable

ATTR = "imureach.tune"  # the study's user attribute holding the spec as JSON


@dataclass(frozen=True)
class TuneSpec:
    model: str  # a name in imureach.tune.models.TUNABLES
    data: str  # dataset folder, as seen by the machine that created the study
    data_hash: str  # the dataset's content hash: every worker must train on the same data
    trials: int  # trials that finish (complete or pruned); failed ones are retried
    seed: int = 0  # training seed of every trial, and the root of the samplers' seeds
    feature_set: str = "all"
    wrist: str = ""  # target model: the wrist checkpoint folder whose estimates it reads
    wrist_hash: str = ""
    train: dict[str, Any] = field(default_factory=dict)  # a trial's training config, before the searched values
    heartbeat_s: float = 10.0  # how often a worker says its trial is alive
    grace_s: float = 60.0  # a trial silent for longer is failed and retried (another machine's worker died)

    def __post_init__(self) -> None:
        tunable(self.model)  # names the known models if not one
        check_trials(self.trials)
        if self.model == "target" and not self.wrist:
            raise InputError("tune: the target model needs a wrist model (--wrist CKPT)")
        if not 0 < self.heartbeat_s < self.grace_s:
            raise InputError(f"tune: need 0 < heartbeat_s < grace_s, got {self.heartbeat_s} and {self.grace_s}")

    @property
    def tunable(self) -> Tunable:
        return tunable(self.model)

    def train_config(self) -> TrainConfig:
        return from_dict(self.tunable.train_class, self.train, "tune.train")


def check_trials(trials: int) -> None:
    if trials < 1:
        raise InputError(f"tune: --trials must be at least 1, got {trials}")


def spec_of(study: optuna.Study) -> TuneSpec:
    text = study.user_attrs.get(ATTR)
    if text is None:
        raise InputError(f"study {study.study_name!r} was not created by `imureach tune` (no {ATTR} attribute); "
                         "create it with `imureach tune create`")
    return from_dict(TuneSpec, json.loads(text), f"study {study.study_name}")


def store_spec(study: optuna.Study, spec: TuneSpec) -> None:
    study.set_user_attr(ATTR, json.dumps(to_dict(spec)))
