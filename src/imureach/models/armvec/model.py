"""The arm-vector model: what the bands see kept apart from what they cannot.

The wrist in the board frame is the shoulder's place plus the arm vector (wrist - shoulder, m,
board frame: aligned with gravity and the board's heading). The MLP estimates the arm vector from
one IMU sample; the shoulder is a separate, explicit estimate: a prior from the training split
(mean and per-axis spread of the shoulder marker), kept as buffers in the checkpoint, which the
run time may replace (calibration, a torso band) without retraining.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from imureach.models.armvec.config import ArmVecModelConfig
from imureach.models.wrist.model import WristMLP


class ArmVecMLP(WristMLP):
    kind = "armvec"

    def __init__(self, config: ArmVecModelConfig, n_inputs: int) -> None:
        super().__init__(config, n_inputs)  # the output normalisation is the arm vector's
        self.register_buffer("shoulder_mean", torch.zeros(3))  # m, board frame
        self.register_buffer("shoulder_std", torch.zeros(3))  # m, per axis, across training frames

    def set_shoulder_prior(self, mean, std) -> None:
        """``mean``, ``std``: (3,) m, board frame, of the training split's shoulder marker."""
        self.shoulder_mean.copy_(torch.as_tensor(np.asarray(mean), dtype=torch.float32))
        self.shoulder_std.copy_(torch.as_tensor(np.asarray(std), dtype=torch.float32))

    def arm_vector(self, samples: torch.Tensor) -> torch.Tensor:
        """(..., C) IMU values of the feature set, physical units -> (..., 3) wrist - shoulder, m."""
        return self.to_output(self.net(self.standardize(samples)))

    def predict(self, samples: torch.Tensor, shoulder: torch.Tensor | None = None) -> torch.Tensor:
        """(..., 3) wrist position, m: ``shoulder`` ((..., 3) m, board frame; default the prior)
        plus the arm vector."""
        return (self.shoulder_mean if shoulder is None else shoulder) + self.arm_vector(samples)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Training step: mean Euclidean error in mm between the arm vector and ``batch['arm']``."""
        error_mm = 1000.0 * torch.linalg.vector_norm(self.arm_vector(batch["imu"]) - batch["arm"], dim=-1)
        loss = error_mm.mean()
        return loss, {"error_mm": float(loss.detach())}


class SeparatedGraph(nn.Module):
    """The exported graph: (samples (B, C), shoulder (B, 3) m) -> (wrist, arm vector, shoulder), each
    (B, 3) m. The shoulder is an input, so a run time replaces the prior with no other change."""

    def __init__(self, model: ArmVecMLP) -> None:
        super().__init__()
        self.model = model

    def forward(self, inputs: torch.Tensor, shoulder_m: torch.Tensor):
        arm = self.model.arm_vector(inputs)
        return shoulder_m + arm, arm, shoulder_m + 0.0  # + 0: an output of its own, not the input's name
