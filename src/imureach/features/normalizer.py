"""Per-feature standardisation statistics, fitted on training data only (scikit-learn conventions)."""

from __future__ import annotations

import numpy as np


class Normalizer:
    """Learns ``mean_`` and ``scale_`` per feature for z = (x - mean_) / scale_, which the model
    applies itself (``models.normalized``: the statistics travel inside the checkpoint)."""

    def __init__(self, min_scale: float = 1e-6) -> None:
        self.min_scale = min_scale

    def fit(self, values: np.ndarray) -> "Normalizer":
        """``values`` (N, C) or (..., C); statistics over every axis but the last."""
        flat = np.asarray(values, dtype=np.float64).reshape(-1, np.shape(values)[-1])
        self.mean_ = flat.mean(axis=0)
        self.scale_ = np.maximum(flat.std(axis=0), self.min_scale)
        return self
