"""The recurrent target predictor: per-step inputs from the reach's start -> the final wrist position
at every step (m, board frame), offline over whole sequences and online one step at a time."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from imureach.models.normalized import NormalizedModule
from imureach.models.recurrent.config import RecurrentModelConfig


class RecurrentTarget(NormalizedModule):
    """A GRU and a small head. The online state is (B, layers * hidden + 1): every layer's hidden
    state, then the samples since the reach's start (held at ``time_horizon``), so that one step
    costs the same however long the reach has run."""

    def __init__(self, config: RecurrentModelConfig, n_inputs: int) -> None:
        super().__init__(n_inputs)
        self.config = config
        self.gru = nn.GRU(n_inputs + config.time_input, config.hidden_size, config.layers, batch_first=True,
                          dropout=config.dropout if config.layers > 1 else 0.0)
        self.head = nn.Sequential(nn.Linear(config.hidden_size, config.head_hidden), nn.ReLU(),
                                  nn.Linear(config.head_hidden, 3))

    def predict_sequence(self, inputs: torch.Tensor) -> torch.Tensor:
        """(B, T, n_in) per-step inputs from the reach's first sample, physical units -> (B, T, 3) m."""
        return self.to_output(self.head(self.hidden_sequence(inputs)))

    def step(self, inputs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """(B, n_in) one sample's inputs and (B, state_size) state -> (B, 3) target, m, and the next
        state (a subclass's outputs between them too: :meth:`steps` on a block of one)."""
        return self.steps(inputs[:, None], state)

    def steps(self, inputs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, L, n_in) the inputs of L consecutive samples and (B, state_size) the state before
        them -> (B, 3) the target after the last, m, and the state after it."""
        out, next_state = self.hidden_steps(inputs, state)
        return self.to_output(self.head(out)), next_state

    def hidden_sequence(self, inputs: torch.Tensor) -> torch.Tensor:
        """(B, T, n_in) per-step inputs from the reach's first sample -> (B, T, hidden) the last layer's states."""
        steps = torch.arange(inputs.shape[1], dtype=torch.float32).clamp(max=self.config.time_horizon)
        sequence, _ = self.gru(self._features(inputs, steps.expand(inputs.shape[0], -1)[..., None]))
        return sequence

    def hidden_steps(self, inputs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, L, n_in) the inputs of L consecutive samples and (B, state_size) the state before them
        -> (B, hidden) the last layer's state after the last sample, and the online state after it.
        One GRU call for the block: a reach found late replays its samples in one call, not L."""
        layers, hidden_size = self.config.layers, self.config.hidden_size
        hidden = state[:, :-1].reshape(-1, layers, hidden_size).transpose(0, 1).contiguous()
        count = state[:, -1:]
        steps = torch.arange(inputs.shape[1], dtype=torch.float32)
        out, hidden = self.gru(self._features(inputs, (count + steps).clamp(max=self.config.time_horizon)[..., None]),
                               hidden)
        next_count = (count + inputs.shape[1]).clamp(max=self.config.time_horizon)
        next_state = torch.cat([hidden.transpose(0, 1).reshape(-1, layers * hidden_size), next_count], dim=1)
        return out[:, -1], next_state

    def initial_state(self, batch: int = 1) -> np.ndarray:
        """(batch, state_size) float32 state before a reach's first sample: zeros."""
        return np.zeros((batch, self.config.state_size), dtype=np.float32)

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Training step on whole sequences: ``inputs`` (B, T, n_in), ``target`` (B, 3) m and the
        per-step loss ``weights`` (T,), mean 1; the loss is the weighted mean Euclidean error, mm."""
        predicted = self.predict_sequence(batch["inputs"])
        error_mm = 1000.0 * torch.linalg.vector_norm(predicted - batch["target"][:, None], dim=-1)
        loss = (error_mm * batch["weights"]).mean()
        return loss, {"error_mm": float(error_mm.detach().mean())}

    def _features(self, inputs: torch.Tensor, steps: torch.Tensor) -> torch.Tensor:
        """(B, T, n_in) physical inputs and (B, T, 1) samples since the start -> the GRU's inputs."""
        z = self.standardize(inputs)
        if not self.config.time_input:
            return z
        return torch.cat([z, steps / self.config.time_horizon], dim=-1)


@torch.no_grad()
def predict_from_start(model: RecurrentTarget, inputs: np.ndarray, batch: int = 256) -> np.ndarray:
    """(E, T, 3) m targets at every frame for (E, T, n_in) per-step inputs, each episode a reach from its
    first sample."""
    tensor = torch.from_numpy(np.ascontiguousarray(inputs, dtype=np.float32))
    return torch.cat([model.predict_sequence(tensor[i:i + batch]) for i in range(0, len(tensor), batch)]).numpy()


class Step(nn.Module):
    """The exported graph: (inputs (B, L, n_in) of L consecutive samples, state (B, state_size))
    -> (target (B, 3) m after the last, next state)."""

    def __init__(self, model: RecurrentTarget) -> None:
        super().__init__()
        self.model = model

    def forward(self, inputs: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.model.steps(inputs, state)
