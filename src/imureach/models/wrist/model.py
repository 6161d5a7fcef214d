"""The wrist-position MLP: one IMU sample (physical units) -> wrist position (m, board frame).

Normalisation lives inside the module as buffers, so a checkpoint or an ONNX export takes raw
sensor values and returns metres, with nothing else to carry along.
"""

from __future__ import annotations

import torch
from torch import nn

from imureach.models.normalized import NormalizedModule
from imureach.models.wrist.config import WristModelConfig


class WristMLP(NormalizedModule):
    kind = "wrist"

    def __init__(self, config: WristModelConfig, n_inputs: int) -> None:
        super().__init__(n_inputs)
        self.config = config
        layers: list[nn.Module] = []
        width = n_inputs
        for hidden in config.hidden_sizes:
            layers += [nn.Linear(width, hidden), nn.ReLU()]
            if config.dropout:
                layers.append(nn.Dropout(config.dropout))
            width = hidden
        layers.append(nn.Linear(width, 3))
        self.net = nn.Sequential(*layers)

    def predict(self, samples: torch.Tensor) -> torch.Tensor:
        """(..., C) IMU values of the feature set, physical units -> (..., 3) wrist position, m."""
        return self.to_output(self.net(self.standardize(samples)))

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Training step: mean Euclidean error in mm between prediction and ``batch['wrist']``."""
        error_mm = 1000.0 * torch.linalg.vector_norm(self.predict(batch["imu"]) - batch["wrist"], dim=-1)
        loss = error_mm.mean()
        return loss, {"error_mm": float(loss.detach())}
