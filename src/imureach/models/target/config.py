"""Configuration of the target predictor: LSTM-Pos, and the plain LSTM it is compared with."""

from __future__ import annotations

from dataclasses import dataclass

from imureach.errors import InputError
from imureach.features.sets import FEATURE_SETS

# What each window step feeds the LSTMs: the paper's eq. (11), eq. (12), and the plain LSTM.
TARGET_INPUTS = ("positions", "raw+positions", "raw")


@dataclass(frozen=True)
class TargetModelConfig:
    """Paper Fig. 6: a first row of ``branches`` parallel LSTM layers (each with its own input
    dropout), ``rows`` rows in depth, the branches' last hidden states combined by a 3-layer CNN
    and a fully connected head with one hidden layer of ``head_hidden`` units."""

    input: str = "positions"
    feature_set: str = "all"  # raw channels, when ``input`` includes them
    window: int = 60  # H, samples
    branches: int = 4  # a
    rows: int = 2  # b
    hidden_size: int = 24  # m: 33,587 parameters with the defaults (the paper's model: 42,291)
    dropout: float = 0.1
    cnn_channels: int = 8
    head_hidden: int = 14

    def __post_init__(self) -> None:
        if self.input not in TARGET_INPUTS:
            raise InputError(f"target model: input must be one of {TARGET_INPUTS}, got {self.input!r}")
        if self.feature_set not in FEATURE_SETS:
            raise InputError(f"target model: unknown feature_set {self.feature_set!r}; choose from {sorted(FEATURE_SETS)}")
        for name in ("window", "branches", "rows", "hidden_size", "cnn_channels", "head_hidden"):
            if getattr(self, name) < 1:
                raise InputError(f"target model: {name} must be at least 1, got {getattr(self, name)}")

    @property
    def uses_positions(self) -> bool:
        return "positions" in self.input

    @property
    def uses_raw(self) -> bool:
        return "raw" in self.input

    @property
    def name(self) -> str:
        return "lstm" if self.input == "raw" else "lstm_pos"
