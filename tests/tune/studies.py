"""Small studies for the tuning tests: the shared tiny dataset, two epochs per trial."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from imureach.config import to_dict
from imureach.data.dataset import Dataset
from imureach.train.curriculum import CurriculumConfig
from imureach.tune.models import tunable
from imureach.tune.spec import TuneSpec


def tiny_spec(dataset_dir: Path, dataset: Dataset, trials: int, epochs: int = 2,
              curriculum: CurriculumConfig | None = None, **changes) -> TuneSpec:
    train = dataclasses.replace(tunable("wrist").trial_train, epochs=epochs)
    if curriculum is not None:
        train = dataclasses.replace(train, curriculum=curriculum)
    return TuneSpec(model="wrist", data=str(dataset_dir), data_hash=dataset.meta.content_hash, trials=trials,
                    train=to_dict(train), **changes)
