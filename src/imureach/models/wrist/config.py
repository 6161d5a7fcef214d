"""Configuration of the wrist-position MLP."""

from __future__ import annotations

from dataclasses import dataclass

from imureach.errors import InputError
from imureach.features.sets import FEATURE_SETS


@dataclass(frozen=True)
class WristModelConfig:
    """An MLP from one IMU sample to the wrist position; the paper's best: 3 x 512, ReLU."""

    feature_set: str = "all"
    hidden_sizes: tuple[int, ...] = (512, 512, 512)
    dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.feature_set not in FEATURE_SETS:
            raise InputError(f"wrist model: unknown feature_set {self.feature_set!r}; choose from {sorted(FEATURE_SETS)}")
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise InputError(f"wrist model: hidden_sizes must be positive widths, got {self.hidden_sizes}")
        if not 0.0 <= self.dropout < 1.0:
            raise InputError(f"wrist model: dropout must be in [0, 1), got {self.dropout}")
