"""The target predictor: a window of the last H samples -> the final wrist position (m, board frame)."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from imureach.models.normalized import NormalizedModule
from imureach.models.target.config import TargetModelConfig


def assemble_inputs(config: TargetModelConfig, raw: np.ndarray | None, positions: np.ndarray | None) -> np.ndarray:
    """Per-step model input (..., n_in): raw channels, then wrist estimates (eq. 12), or one of them."""
    parts = []
    if config.uses_raw:
        parts.append(raw)
    if config.uses_positions:
        parts.append(positions)
    return np.concatenate(parts, axis=-1).astype(np.float32)


class TargetLSTM(NormalizedModule):
    kind = "target"

    def __init__(self, config: TargetModelConfig, n_inputs: int) -> None:
        super().__init__(n_inputs)
        self.config = config
        m = config.hidden_size
        self.branch_dropout = nn.ModuleList(nn.Dropout(config.dropout) for _ in range(config.branches))
        self.rows = nn.ModuleList(
            nn.ModuleList(nn.LSTM(n_inputs if row == 0 else m, m, batch_first=True) for _ in range(config.branches))
            for row in range(config.rows)
        )
        c = config.cnn_channels
        self.cnn = nn.Sequential(
            nn.Conv1d(config.branches, c, 3, padding=1), nn.ReLU(),
            nn.Conv1d(c, c, 3, padding=1), nn.ReLU(),
            nn.Conv1d(c, c, 3, padding=1), nn.ReLU(),
        )
        self.head = nn.Sequential(nn.Linear(c * m, config.head_hidden), nn.ReLU(), nn.Linear(config.head_hidden, 3))

    def predict(self, windows: torch.Tensor) -> torch.Tensor:
        """(B, H, n_in) per-step inputs, physical units (m for positions) -> (B, 3) target, m."""
        z = self.standardize(windows)
        last_states = []
        for branch in range(self.config.branches):
            sequence = self.branch_dropout[branch](z)
            for row in self.rows:
                sequence, _ = row[branch](sequence)
            last_states.append(sequence[:, -1])
        combined = self.cnn(torch.stack(last_states, dim=1))  # (B, channels, m)
        return self.to_output(self.head(combined.flatten(1)))

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Training step: mean Euclidean error in mm between prediction and ``batch['target']``."""
        error_mm = 1000.0 * torch.linalg.vector_norm(self.predict(batch["windows"]) - batch["target"], dim=-1)
        loss = error_mm.mean()
        return loss, {"error_mm": float(loss.detach())}
