"""Shared tiny trained models for the training and checkpoint tests.

Torch runs single-threaded here: the models are tiny, and on a 2-core machine with anything
else running, OpenMP's spinning threads make an LSTM's backward pass ~100x slower.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from imureach.data.dataset import Dataset, read_dataset
from imureach.models.checkpoint import Checkpoint, save_checkpoint
from imureach.models.target import TargetModelConfig
from imureach.models.wrist import WristModelConfig
from imureach.train.curriculum import CurriculumConfig
from imureach.train.target import TargetTrainConfig, train_target
from imureach.train.wrist import WristTrainConfig, train_wrist

DIRECT = CurriculumConfig(enabled=False)
TINY_WRIST = WristModelConfig(hidden_sizes=(16,))
TINY_WRIST_TRAIN = WristTrainConfig(epochs=2, curriculum=DIRECT)
TINY_TARGET = TargetModelConfig(window=10, branches=2, rows=1, hidden_size=8)
TINY_TARGET_TRAIN = TargetTrainConfig(epochs=2, curriculum=DIRECT)


@pytest.fixture(scope="session", autouse=True)
def _single_threaded_torch():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="session")
def written_dataset(small_dataset_dir: Path) -> Dataset:
    """``small_dataset`` read back from its folder: same frames, and a real content hash."""
    return read_dataset(small_dataset_dir)


@pytest.fixture(scope="session")
def tiny_wrist(written_dataset: Dataset) -> Checkpoint:
    torch.manual_seed(0)
    return train_wrist(written_dataset, TINY_WRIST, TINY_WRIST_TRAIN, progress=False)


@pytest.fixture(scope="session")
def tiny_target(written_dataset: Dataset, tiny_wrist: Checkpoint) -> Checkpoint:
    torch.manual_seed(0)
    return train_target(written_dataset, tiny_wrist, TINY_TARGET, TINY_TARGET_TRAIN, progress=False)


@pytest.fixture(scope="session")
def saved_wrist_dir(tiny_wrist: Checkpoint, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_checkpoint(tiny_wrist, tmp_path_factory.mktemp("checkpoints") / "wrist")


@pytest.fixture(scope="session")
def saved_target_dir(tiny_target: Checkpoint, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return save_checkpoint(tiny_target, tmp_path_factory.mktemp("checkpoints") / "target")


@pytest.fixture(scope="session")
def tiny_armvec(written_dataset: Dataset) -> Checkpoint:
    """The arm-vector model, as small and briefly trained as ``tiny_wrist``."""
    from imureach.models.armvec import ArmVecModelConfig
    from imureach.train.armvec import train_armvec

    config = ArmVecModelConfig(hidden_sizes=(16,), shoulder_hidden_sizes=(16,))
    return train_armvec(written_dataset, config, TINY_WRIST_TRAIN, progress=False)


@pytest.fixture(scope="session")
def tiny_mount_armvec(written_dataset: Dataset) -> Checkpoint:
    """``tiny_armvec`` reading the bands in the mount's frames (imureach.features.mount)."""
    from imureach.models.armvec import ArmVecModelConfig
    from imureach.train.armvec import train_armvec

    config = ArmVecModelConfig(hidden_sizes=(16,), shoulder_hidden_sizes=(16,), mount_frame=True)
    return train_armvec(written_dataset, config, TINY_WRIST_TRAIN, progress=False)


@pytest.fixture(scope="session")
def tiny_mount_target(written_dataset: Dataset, tiny_mount_armvec: Checkpoint) -> Checkpoint:
    """LSTM-Pos on ``tiny_mount_armvec``."""
    torch.manual_seed(0)
    return train_target(written_dataset, tiny_mount_armvec, TINY_TARGET, TINY_TARGET_TRAIN, progress=False)
