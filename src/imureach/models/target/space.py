"""What `imureach tune` searches for LSTM-Pos: the paper's a (branches), b (rows), m (hidden
size), the CNN, the head and the window H, with dropout, batch size, learning rate and weight decay."""

from __future__ import annotations

from typing import Any

from optuna.distributions import BaseDistribution, CategoricalDistribution, FloatDistribution, IntDistribution

from imureach.models.target.config import TargetModelConfig

SPACE: dict[str, BaseDistribution] = {
    "window": CategoricalDistribution((20, 30, 40, 60)),  # H, samples
    "branches": IntDistribution(1, 6),  # a
    "rows": IntDistribution(1, 3),  # b
    "hidden_size": IntDistribution(8, 64, log=True),  # m
    "cnn_channels": IntDistribution(4, 16),
    "head_hidden": IntDistribution(8, 32),
    "dropout": FloatDistribution(0.0, 0.3),
    "batch_size": CategoricalDistribution((128, 256, 512)),
    "learning_rate": FloatDistribution(3e-4, 1e-2, log=True),
    "weight_decay": FloatDistribution(1e-7, 1e-3, log=True),
}

# Parameters of the training config rather than of the model.
TRAIN_PARAMS = ("batch_size", "learning_rate", "weight_decay")

# TargetModelConfig() and the training defaults as a point of SPACE: a study's first trial.
DEFAULT: dict[str, Any] = {"window": 60, "branches": 4, "rows": 2, "hidden_size": 24, "cnn_channels": 8,
                           "head_hidden": 14, "dropout": 0.1, "batch_size": 256, "learning_rate": 2e-3,
                           "weight_decay": 1e-5}

_MODEL_PARAMS = ("window", "branches", "rows", "hidden_size", "cnn_channels", "head_hidden")


def model_config(params: dict[str, Any], feature_set: str = "all", input: str = "positions") -> TargetModelConfig:
    sizes = {name: int(params[name]) for name in _MODEL_PARAMS}
    return TargetModelConfig(input=input, feature_set=feature_set, dropout=float(params["dropout"]), **sizes)
