"""The wrist MLP and LSTM-Pos trained together on a named training profile, and the model that
the rendezvous study uses when none is given: the demo's, or one trained now."""

from __future__ import annotations

from pathlib import Path

from imureach.data.dataset import Dataset
from imureach.models.checkpoint import Checkpoint, save_checkpoint
from imureach.models.target import TargetModelConfig
from imureach.models.wrist import WristModelConfig
from imureach.sim.config import SimulatorConfig
from imureach.sim.simulator import simulate_dataset
from imureach.train.profiles import TrainingProfile, training_profile
from imureach.train.target import train_target
from imureach.train.wrist import train_wrist

DEMO_MODEL = Path("imureach-demo") / "models" / "lstm_pos"


def train_pair(dataset: Dataset, training: TrainingProfile, folder: Path,
               progress: bool = True) -> tuple[Checkpoint, Checkpoint]:
    """The default wrist MLP, then LSTM-Pos on its estimates, both trained as ``training`` says;
    saved as ``folder/wrist`` and ``folder/lstm_pos``."""
    wrist = train_wrist(dataset, WristModelConfig(), training.wrist, progress=progress)
    save_checkpoint(wrist, folder / "wrist")
    target = train_target(dataset, wrist, TargetModelConfig(), training.target, progress=progress)
    save_checkpoint(target, folder / "lstm_pos")
    return wrist, target


def train_default_models(folder: Path, profile: str = "quick", seed: int = 0) -> Path:
    """The default campaign (p1 only, simulator seed ``seed``), then ``train_pair`` on the named
    training profile from the same seed; returns the LSTM-Pos checkpoint folder."""
    dataset = simulate_dataset(SimulatorConfig(seed=seed))
    train_pair(dataset, training_profile(profile).with_seed(seed), folder)
    return folder / "lstm_pos"


def default_model(out: Path, seed: int = 0) -> tuple[Path, str]:
    """The demo's LSTM-Pos if ``imureach demo`` has run here, else one trained now on the quick
    profile (the training participant p1 only; about a minute on 2 cores) into ``out/models``.
    Returns the checkpoint folder and a line saying which."""
    if (DEMO_MODEL / "model.safetensors").exists():
        return DEMO_MODEL, f"the demo's model {DEMO_MODEL}"
    target = out / "models" / "lstm_pos"
    if (target / "model.safetensors").exists():
        return target, f"{target} (trained earlier, quick profile)"
    train_default_models(out / "models", "quick", seed)
    return target, f"{target} (trained now on the quick profile: the default campaign of p1, seed {seed})"
