"""What `imureach tune` searches for the wrist MLP: the paper's layers, widths, batch size,
learning rate and weight decay, plus dropout. Every layer has the same width, as in the
paper's best model (3 x 512)."""

from __future__ import annotations

from typing import Any

from optuna.distributions import BaseDistribution, CategoricalDistribution, FloatDistribution, IntDistribution

from imureach.models.wrist.config import WristModelConfig

SPACE: dict[str, BaseDistribution] = {
    "layers": IntDistribution(1, 4),
    "width": IntDistribution(32, 1024, log=True),
    "dropout": FloatDistribution(0.0, 0.3),
    "batch_size": CategoricalDistribution((64, 128, 256, 512)),
    "learning_rate": FloatDistribution(1e-4, 1e-2, log=True),
    "weight_decay": FloatDistribution(1e-7, 1e-3, log=True),
}

# Parameters of the training config rather than of the model.
TRAIN_PARAMS = ("batch_size", "learning_rate", "weight_decay")

# The default configuration (WristModelConfig() and the training defaults) as a point of SPACE:
# a study's first trial, so the search starts from it.
DEFAULT: dict[str, Any] = {"layers": 3, "width": 512, "dropout": 0.0, "batch_size": 256, "learning_rate": 1e-3,
                           "weight_decay": 1e-5}


def model_config(params: dict[str, Any], feature_set: str = "all") -> WristModelConfig:
    return WristModelConfig(feature_set=feature_set, hidden_sizes=(int(params["width"]),) * int(params["layers"]),
                            dropout=float(params["dropout"]))
