"""Models that carry their own input and output normalisation as buffers.

Checkpoints and exports then take raw sensor values in SI units and return metres: nothing else
has to travel with the weights.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn


class NormalizedModule(nn.Module):
    def __init__(self, n_inputs: int, n_outputs: int = 3) -> None:
        super().__init__()
        self.register_buffer("input_mean", torch.zeros(n_inputs))
        self.register_buffer("input_scale", torch.ones(n_inputs))
        self.register_buffer("output_mean", torch.zeros(n_outputs))
        self.register_buffer("output_scale", torch.ones(n_outputs))

    def set_normalization(self, input_mean, input_scale, output_mean, output_scale) -> None:
        for name, value in zip(
            ("input_mean", "input_scale", "output_mean", "output_scale"),
            (input_mean, input_scale, output_mean, output_scale),
        ):
            getattr(self, name).copy_(torch.as_tensor(np.asarray(value), dtype=torch.float32))

    def standardize(self, inputs: torch.Tensor) -> torch.Tensor:
        return (inputs - self.input_mean) / self.input_scale

    def to_output(self, standardized: torch.Tensor) -> torch.Tensor:
        return standardized * self.output_scale + self.output_mean
