"""Which target model the rendezvous study uses when none is given."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

DEMO_MODEL = Path("imureach-demo") / "models" / "lstm_pos"


def default_model(out: Path, seed: int = 0) -> tuple[Path, str]:
    """The demo's LSTM-Pos if ``imureach demo`` has run here, else one trained now on the quick
    profile (the training participant p1 only; about a minute on 2 cores) into ``out/models``.
    Returns the checkpoint folder and a line saying which."""
    if (DEMO_MODEL / "model.safetensors").exists():
        return DEMO_MODEL, f"the demo's model {DEMO_MODEL}"
    target = out / "models" / "lstm_pos"
    if (target / "model.safetensors").exists():
        return target, f"{target} (trained earlier, quick profile)"
    train_quick_models(out / "models", seed)
    return target, f"{target} (trained now on the quick profile: the default campaign of p1, seed {seed})"


def train_quick_models(folder: Path, seed: int = 0) -> Path:
    """Simulate the default campaign (p1 only) and train the wrist MLP and LSTM-Pos as the demo does."""
    from imureach.demo import QUICK_TARGET, QUICK_WRIST

    return train_models(folder, QUICK_WRIST, QUICK_TARGET, seed)


def train_full_models(folder: Path, seed: int = 0) -> Path:
    """The same on the full profile's training (``imureach reproduce --profile full``): the default epochs and curriculum."""
    from imureach.study.profiles import full

    profile = full()
    return train_models(folder, profile.wrist_train, profile.target_train, seed)


def train_models(folder: Path, wrist_train, target_train, seed: int = 0) -> Path:
    """The default campaign (p1 only, simulator seed ``seed``), then the wrist MLP and LSTM-Pos
    with the given training configs; returns the LSTM-Pos checkpoint folder."""
    from imureach.models.checkpoint import save_checkpoint
    from imureach.models.target import TargetModelConfig
    from imureach.models.wrist import WristModelConfig
    from imureach.sim.config import SimulatorConfig
    from imureach.sim.simulator import simulate_dataset
    from imureach.train.target import train_target
    from imureach.train.wrist import train_wrist

    dataset = simulate_dataset(SimulatorConfig(seed=seed))
    wrist = train_wrist(dataset, WristModelConfig(), replace(wrist_train, seed=seed))
    save_checkpoint(wrist, folder / "wrist")
    target = train_target(dataset, wrist, TargetModelConfig(), replace(target_train, seed=seed))
    return save_checkpoint(target, folder / "lstm_pos")
