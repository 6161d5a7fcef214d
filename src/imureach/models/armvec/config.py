"""Configuration of the arm-vector MLP: the wrist MLP's layers, on another label."""

from __future__ import annotations

from dataclasses import dataclass

from imureach.models.wrist.config import WristModelConfig


@dataclass(frozen=True)
class ArmVecModelConfig(WristModelConfig):
    """An MLP from one IMU sample to the arm vector (wrist - shoulder); the same sizes and bounds
    as the wrist MLP (3 x 512, ReLU)."""
