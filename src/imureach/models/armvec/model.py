"""The arm-vector model: what the bands see kept apart from what they cannot.

The wrist in the board frame is the shoulder's place plus the arm vector (wrist - shoulder, m,
board frame: aligned with gravity and the board's heading). One MLP estimates the arm vector from
one IMU sample; the shoulder is a separate, explicit estimate: a second MLP from the same sample
(the arm's pose tells something of the stance: a seated person's upper arm hangs otherwise, a
turned person's arm points across), or, without that head, the training split's mean shoulder.
``shoulder_std`` is the estimate's uncertainty per axis. With ``body_inputs`` the sample's last
three values are the person's height and segment lengths (imureach.models.body); with
``torso_inputs`` the torso band's features and a presence flag come after them
(imureach.models.armvec.torso), read by the shoulder head alone (the arm vector is what the arm's
bands see; the torso tells how the body is turned), which ignores the features of a sample whose
flag is 0. A run time that knows the shoulder better (calibration) gives it in place of the estimate, row by
row; NaN rows keep the model's own. With ``trunk_lean`` the model also holds the trunk's lean
estimator (imureach.models.armvec.lean), which the streaming predictor adds to a given shoulder.
With ``mount_frame`` the samples it reads are the bands' vectors in the nominal mount's frames
(imureach.features.mount), which every run time makes from the raw ones with ``device()`` and the
session's mount.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from imureach.features.device import DeviceCalibration
from imureach.models.armvec.config import ArmVecModelConfig
from imureach.models.armvec.lean import N_FEATURES, LeanFit
from imureach.models.wrist.model import WristMLP

N_DEVICE = 42  # DeviceCalibration.to_vector: 21 numbers per arm band


class GatedMLP(WristMLP):
    """A wrist MLP whose last ``torso_width`` inputs (0: none) are torso features and a presence
    flag: where the flag is 0 the features count as their training mean, whatever they hold (NaN
    included), and the flag enters the network as it is, 0 or 1."""

    def __init__(self, config, n_inputs: int, torso_width: int = 0) -> None:
        super().__init__(config, n_inputs)
        self.torso_width = torso_width

    def standardize(self, inputs: torch.Tensor) -> torch.Tensor:
        standardized = super().standardize(inputs)
        if not self.torso_width:
            return standardized
        present = inputs[..., -1:] > 0.5
        features = standardized[..., -self.torso_width:-1]
        gated = torch.where(present, features, torch.zeros_like(features))
        return torch.cat([standardized[..., :-self.torso_width], gated, present.to(standardized.dtype)], dim=-1)


class ArmVecMLP(WristMLP):
    kind = "armvec"

    def __init__(self, config: ArmVecModelConfig, n_inputs: int) -> None:
        # the arm vector's network reads the inputs before the torso's: the same network, drawn from the
        # same seed, as a model's without torso inputs; the output normalisation is the arm vector's
        super().__init__(config, n_inputs - config.torso_width)
        if config.torso_width:  # the input normalisation covers every input, the torso's too (one input tensor)
            self.register_buffer("input_mean", torch.zeros(n_inputs))
            self.register_buffer("input_scale", torch.ones(n_inputs))
        self.register_buffer("shoulder_mean", torch.zeros(3))  # m, board frame: the training split's mean
        self.register_buffer("shoulder_std", torch.zeros(3))  # m, per axis: the estimate's uncertainty
        self.shoulder_head = (GatedMLP(config.shoulder_config(), n_inputs, config.torso_width)
                              if config.shoulder_hidden_sizes else None)
        if config.mount_frame:  # the device's errors, fitted on the training split (imureach.features.device)
            self.register_buffer("device_calibration", torch.zeros(N_DEVICE))
        if config.trunk_lean:  # the lean estimator (imureach.models.armvec.lean), fitted after training
            self.register_buffer("lean_mean", torch.zeros(N_FEATURES))
            self.register_buffer("lean_scale", torch.ones(N_FEATURES))
            self.register_buffer("lean_weights", torch.zeros(N_FEATURES + 1, 3))

    def set_lean(self, fit: LeanFit) -> None:
        for name, value in (("lean_mean", fit.mean), ("lean_scale", fit.scale), ("lean_weights", fit.weights)):
            getattr(self, name).copy_(torch.as_tensor(np.asarray(value), dtype=torch.float32))

    def lean(self) -> LeanFit | None:
        """The trunk's lean estimator, or None for a model without one (or whose weights stayed
        zero: none beat adding no lean, so the 60 Hz path skips it)."""
        if not self.config.trunk_lean or not bool(self.lean_weights.any()):
            return None
        return LeanFit(*(getattr(self, name).detach().cpu().numpy().astype(np.float64)
                         for name in ("lean_mean", "lean_scale", "lean_weights")))

    def set_device(self, device: DeviceCalibration) -> None:
        self.device_calibration.copy_(torch.as_tensor(device.to_vector(), dtype=torch.float32))

    def device(self) -> DeviceCalibration | None:
        """The bands' fitted errors a mount-frame model's inputs are corrected by; None for a model that
        reads the bands as they come."""
        if not self.config.mount_frame:
            return None
        return DeviceCalibration.from_vector(self.device_calibration.detach().cpu().numpy().astype(np.float64))

    def reference_body(self) -> np.ndarray | None:
        """(3,) m: the training frames' mean body (imureach.models.body), which stands in where a
        run time gives none; None for a model without body inputs."""
        if not self.config.body_inputs:
            return None
        end = self.input_mean.numel() - self.config.torso_width
        return self.input_mean[end - 3:end].numpy().copy()

    def set_shoulder_prior(self, mean, std) -> None:
        """``mean``: (3,) m, board frame, the training split's mean shoulder; ``std``: (3,) m, the
        shoulder estimate's spread per axis (the training spread for the mean alone)."""
        self.shoulder_mean.copy_(torch.as_tensor(np.asarray(mean), dtype=torch.float32))
        self.shoulder_std.copy_(torch.as_tensor(np.asarray(std), dtype=torch.float32))

    def arm_vector(self, samples: torch.Tensor) -> torch.Tensor:
        """(..., C) IMU values of the feature set, physical units -> (..., 3) wrist - shoulder, m."""
        standardized = self.standardize(samples)
        if self.config.torso_width:
            standardized = standardized[..., :-self.config.torso_width]
        return self.to_output(self.net(standardized))

    def shoulder_estimate(self, samples: torch.Tensor) -> torch.Tensor:
        """(..., C) IMU values -> (..., 3) the model's own shoulder place, m, board frame."""
        if self.shoulder_head is None:
            return self.shoulder_mean.expand(samples.shape[:-1] + (3,))
        return self.shoulder_head.predict(samples)

    def shoulder(self, samples: torch.Tensor, given: torch.Tensor | None = None) -> torch.Tensor:
        """(..., 3) m: ``given`` ((..., 3) or (3,) m, board frame) where it is a number, else the
        model's estimate."""
        estimate = self.shoulder_estimate(samples)
        return estimate if given is None else torch.where(torch.isnan(given), estimate, given)

    def predict(self, samples: torch.Tensor, shoulder: torch.Tensor | None = None) -> torch.Tensor:
        """(..., 3) wrist position, m: the shoulder (given, else estimated) plus the arm vector."""
        return self.shoulder(samples, shoulder) + self.arm_vector(samples)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Training step: mean Euclidean error in mm between the arm vector and ``batch['arm']``
        (the shoulder head is fitted on its own label, see imureach.train.armvec)."""
        error_mm = 1000.0 * torch.linalg.vector_norm(self.arm_vector(batch["imu"]) - batch["arm"], dim=-1)
        loss = error_mm.mean()
        return loss, {"error_mm": float(loss.detach())}


class SeparatedGraph(nn.Module):
    """The exported graph: (samples (B, C), shoulder (B, 3) m) -> (wrist, arm vector, shoulder), each
    (B, 3) m. The shoulder input replaces the model's estimate where it holds numbers; a row of NaN
    keeps the estimate. So a run time replaces it with no other change."""

    def __init__(self, model: ArmVecMLP) -> None:
        super().__init__()
        self.model = model

    def forward(self, inputs: torch.Tensor, shoulder_m: torch.Tensor):
        arm = self.model.arm_vector(inputs)
        shoulder = self.model.shoulder(inputs, shoulder_m)
        return shoulder + arm, arm, shoulder + 0.0  # + 0: an output of its own, never the input's name
