"""Configuration of the wrist-position MLP."""

from __future__ import annotations

from dataclasses import dataclass

from imureach.errors import InputError
from imureach.features.sets import FEATURE_SETS

# Bounds that keep a config (from a command line, a search or a checkpoint file) to a model
# that fits in memory and runs in real time: 8 x 2048 is 30 M parameters, 120 MB.
MAX_LAYERS = 8
MAX_WIDTH = 2048


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class WristModelConfig:
    """An MLP from one IMU sample to the wrist position; the paper's best: 3 x 512, ReLU."""

    feature_set: str = "all"
    hidden_sizes: tuple[int, ...] = (512, 512, 512)
    dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.feature_set not in FEATURE_SETS:
            raise InputError(f"wrist model: unknown feature_set {self.feature_set!r}; "
                             f"choose from {sorted(FEATURE_SETS)}")
        if not 1 <= len(self.hidden_sizes) <= MAX_LAYERS:
            raise InputError(f"wrist model: hidden_sizes must hold 1 to {MAX_LAYERS} layer widths, "
                             f"got {len(self.hidden_sizes)}")
        if not all(_is_int(h) and 1 <= h <= MAX_WIDTH for h in self.hidden_sizes):
            raise InputError(f"wrist model: hidden_sizes must be whole widths from 1 to {MAX_WIDTH}, "
                             f"got {list(self.hidden_sizes)}")
        if not 0.0 <= self.dropout < 1.0:  # NaN fails too
            raise InputError(f"wrist model: dropout must be in [0, 1), got {self.dropout}")
