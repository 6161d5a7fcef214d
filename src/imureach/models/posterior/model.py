"""The cell-posterior target model: per-step inputs from the reach's start -> at every step, a
probability for each cell of the board and a Gaussian (mean and per-axis standard deviation, m,
board frame) about the reach's final wrist if it goes to that cell; its point prediction is the
point of least expected distance under that mixture (imureach.models.posterior.mixture).

Trained on each reach's true cell: the cross-entropy of the cell probabilities, plus the
negative log-likelihood of the final wrist under the true cell's Gaussian. After training, the
probabilities' temperature and the deviations' scale are fitted on the held-out sessions
(imureach.train.posterior), so that the distribution's regions hold as much as they say; both are
buffers of the model, in its checkpoint and its exported graph.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import nn

from imureach.models.posterior.config import PosteriorModelConfig
from imureach.models.posterior.mixture import least_expected_distance
from imureach.models.recurrent.model import RecurrentTarget

PER_CELL = 7  # head outputs per cell: a logit, an offset (3) and a log standard deviation (3)


class CellPosterior(RecurrentTarget):
    """The recurrent model's GRU, and a head of ``PER_CELL * cells`` outputs per step."""

    def __init__(self, config: PosteriorModelConfig, n_inputs: int) -> None:
        super().__init__(config, n_inputs)
        self.head = nn.Sequential(nn.Linear(config.hidden_size, config.head_hidden), nn.ReLU(),
                                  nn.Linear(config.head_hidden, PER_CELL * config.cells))
        # (C, 3) m: each cell's mean final wrist in training (set before training)
        self.register_buffer("anchors", torch.zeros(config.cells, 3))
        self.register_buffer("temperature", torch.ones(1))  # the probabilities' (fitted after training)
        self.register_buffer("sd_scale", torch.ones(1))  # the standard deviations' (fitted after training)

    def distribution_of(self, hidden: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(..., hidden) GRU states -> calibrated (..., C) probabilities, (..., C, 3) means and
        (..., C, 3) standard deviations, m."""
        logits, means, sds = self._raw_distribution(hidden)
        return torch.softmax(logits / self.temperature, dim=-1), means, sds * self.sd_scale

    def _raw_distribution(self, hidden: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Uncalibrated (..., C) logits, (..., C, 3) means and standard deviations, m."""
        config = self.config
        out = self.head(hidden).unflatten(-1, (config.cells, PER_CELL))
        means = self.anchors + config.offset_range_m * torch.tanh(out[..., 1:4])
        sds = config.min_sd_m + nn.functional.softplus(out[..., 4:7] + math.log(math.expm1(0.03)))  # 30 mm at 0
        return out[..., 0], means, sds

    def predict_sequence(self, inputs: torch.Tensor) -> torch.Tensor:
        """(B, T, n_in) per-step inputs from the reach's first sample -> (B, T, 3) m point predictions."""
        probs, means, _ = self.distribution_of(self.hidden_sequence(inputs))
        return least_expected_distance(probs, means)

    def distribution_sequence(self, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B, T, n_in) -> (B, T, C) probabilities, (B, T, C, 3) means and standard deviations, m."""
        return self.distribution_of(self.hidden_sequence(inputs))

    def steps(self, inputs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(B, L, n_in) the inputs of L consecutive samples and (B, state_size) the state before
        them -> after the last: (B, 3) point, m, (B, C) probabilities, (B, C, 3) means and
        standard deviations, m, and the next state."""
        out, next_state = self.hidden_steps(inputs, state)
        probs, means, sds = self.distribution_of(out)
        return least_expected_distance(probs, means), probs, means, sds, next_state

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Training step on whole sequences: ``inputs`` (B, T, n_in), ``target`` (B, 3) m, ``cell``
        (B,) the true cell's index and the per-step ``weights`` (T,), mean 1. The loss: per step,
        the cells' cross-entropy plus the final wrist's negative log-likelihood under the true
        cell's Gaussian (nats, the position in m) plus ``point_weight`` times the point's
        Euclidean error in cm, weighted."""
        hidden = self.hidden_sequence(batch["inputs"])
        logits, means, sds = self._raw_distribution(hidden)
        steps = logits.shape[1]
        cell = batch["cell"][:, None].expand(-1, steps)
        cross_entropy = nn.functional.cross_entropy(logits.flatten(0, 1), cell.flatten(), reduction="none")
        index = cell[..., None, None].expand(-1, -1, 1, 3)
        mean, sd = means.gather(2, index)[:, :, 0], sds.gather(2, index)[:, :, 0]
        z = (batch["target"][:, None] - mean) / sd
        nll = (torch.log(sd) + 0.5 * z * z).sum(-1)
        point = least_expected_distance(torch.softmax(logits, -1), means)
        error_mm = 1000.0 * torch.linalg.vector_norm(point - batch["target"][:, None], dim=-1)
        per_step = cross_entropy.view_as(nll) + nll + self.config.point_weight * error_mm / 10.0
        loss = (per_step * batch["weights"]).mean()
        return loss, {"error_mm": float(error_mm.detach().mean())}


@torch.no_grad()
def predict_distribution(model: CellPosterior, inputs: np.ndarray, batch: int = 128
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(E, T, C) probabilities, (E, T, C, 3) means and standard deviations, m, at every frame, for
    (E, T, n_in) per-step inputs, each episode a reach from its first sample."""
    tensor = torch.from_numpy(np.ascontiguousarray(inputs, dtype=np.float32))
    parts = [model.distribution_sequence(tensor[i:i + batch]) for i in range(0, len(tensor), batch)]
    return tuple(torch.cat([p[k] for p in parts]).numpy() for k in range(3))


class PosteriorStep(nn.Module):
    """The exported graph: (inputs (B, L, n_in) of L consecutive samples, state) -> after the
    last: (point (B, 3) m, probabilities (B, C), means (B, C, 3) m, standard deviations (B, C, 3)
    m, next state)."""

    def __init__(self, model: CellPosterior) -> None:
        super().__init__()
        self.model = model

    def forward(self, inputs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, ...]:
        return self.model.steps(inputs, state)
