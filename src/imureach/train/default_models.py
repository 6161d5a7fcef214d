"""The wrist model and LSTM-Pos trained together on a named training profile, and the model that
the rendezvous study uses when none is given: the demo's, or one trained now.

Two wrist models: the paper's MLP (kind "wrist", trained as the paper trains it) and the best
model here (kind "armvec": the arm vector and the shoulder apart, each from its own MLP, reading
the bands in the nominal mount's frames, each donning's mount fitted from its poses at rest, and
kept at its best held-out epoch; ``benchmarks/bench_armvec.py`` measures them side by side)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from imureach.data.dataset import Dataset
from imureach.errors import InputError
from imureach.models.armvec import ArmVecModelConfig
from imureach.models.checkpoint import Checkpoint, save_checkpoint
from imureach.models.target import TargetModelConfig
from imureach.models.wrist import WristModelConfig
from imureach.sim.config import SimulatorConfig
from imureach.sim.simulator import simulate_dataset
from imureach.train.armvec import train_armvec
from imureach.train.augment import MountAugmentConfig
from imureach.train.profiles import TrainingProfile, training_profile
from imureach.train.target import train_target
from imureach.train.wrist import WristTrainConfig, train_wrist

DEMO_MODEL = Path("imureach-demo") / "models" / "lstm_pos"
WRIST_KINDS = ("wrist", "armvec")  # the paper's MLP; the best model here
BEST_WRIST = "armvec"


BEST_MOUNT_FRAME = True  # the best model reads the bands in the mount's frames (imureach.features.mount)


def best_wrist_training(training: WristTrainConfig, mount_frame: bool = BEST_MOUNT_FRAME) -> WristTrainConfig:
    """The best wrist model's training from a profile's: the epoch of lowest held-out error whatever
    the curriculum's stage, and, for a model that reads the bands as they come, mounting augmentation
    (one in the mount's frames sees each session's mount taken out, and the augmentation's turns
    would put back what the fit removed: bench_armvec measures both)."""
    return dataclasses.replace(training, selection="every_epoch",
                               mount_augment=MountAugmentConfig(enabled=not mount_frame))


def train_wrist_kind(dataset: Dataset, kind: str, training: WristTrainConfig, progress: bool = True,
                     body_inputs: bool = False, torso_inputs: bool = False) -> Checkpoint:
    """A wrist model of ``kind`` (WRIST_KINDS): the paper's MLP as the paper trains it, or the
    armvec model (default sizes, its shoulder head; with ``body_inputs`` the participant's body as
    inputs, for a population; with ``torso_inputs`` the torso band's readings) trained as
    ``best_wrist_training`` says."""
    if (body_inputs or torso_inputs) and kind != "armvec":
        raise InputError(f"body and torso inputs are for the armvec wrist model, not {kind!r}")
    if kind == "wrist":
        return train_wrist(dataset, WristModelConfig(), training, progress=progress)
    if kind == "armvec":
        config = ArmVecModelConfig(body_inputs=body_inputs, torso_inputs=torso_inputs, trunk_lean=torso_inputs,
                                   mount_frame=BEST_MOUNT_FRAME)
        return train_armvec(dataset, config, best_wrist_training(training), progress=progress)
    raise InputError(f"unknown wrist kind {kind!r}; choose from {', '.join(WRIST_KINDS)}")


def target_folder(wrist_kind: str) -> str:
    """The LSTM-Pos checkpoint's folder name for a wrist kind: lstm_pos on the paper's MLP."""
    return "lstm_pos" if wrist_kind == "wrist" else f"lstm_pos_{wrist_kind}"


def train_pair(dataset: Dataset, training: TrainingProfile, folder: Path, progress: bool = True,
               wrist_kind: str = "wrist", body_inputs: bool = False,
               torso_inputs: bool = False) -> tuple[Checkpoint, Checkpoint]:
    """A wrist model of ``wrist_kind``, then LSTM-Pos on its estimates, both trained as
    ``training`` says; saved as ``folder/<wrist_kind>`` and ``folder/<target_folder(wrist_kind)>``."""
    wrist = train_wrist_kind(dataset, wrist_kind, training.wrist, progress, body_inputs, torso_inputs)
    save_checkpoint(wrist, folder / wrist_kind)
    target = train_target(dataset, wrist, TargetModelConfig(), training.target, progress=progress)
    save_checkpoint(target, folder / target_folder(wrist_kind))
    return wrist, target


def train_default_models(folder: Path, profile: str = "quick", seed: int = 0, wrist_kind: str = "wrist") -> Path:
    """The default campaign (p1 only, simulator seed ``seed``), then ``train_pair`` on the named
    training profile from the same seed; returns the LSTM-Pos checkpoint folder."""
    dataset = simulate_dataset(SimulatorConfig(seed=seed))
    train_pair(dataset, training_profile(profile).with_seed(seed), folder, wrist_kind=wrist_kind)
    return folder / target_folder(wrist_kind)


def default_model(out: Path, seed: int = 0, wrist_kind: str = BEST_WRIST) -> tuple[Path, str]:
    """The demo's LSTM-Pos on a ``wrist_kind`` wrist model if ``imureach demo`` has run here, else
    one trained now on the quick profile (the training participant p1 only; about a minute on 2
    cores) into ``out/models``. Returns the checkpoint folder and a line saying which."""
    name = target_folder(wrist_kind)
    demo = DEMO_MODEL.parent / name
    if (demo / "model.safetensors").exists():
        return demo, f"the demo's model {demo}"
    target = out / "models" / name
    if (target / "model.safetensors").exists():
        return target, f"{target} (trained earlier, quick profile)"
    train_default_models(out / "models", "quick", seed, wrist_kind)
    return target, f"{target} (trained now on the quick profile: the default campaign of p1, seed {seed})"
