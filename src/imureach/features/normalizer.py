"""Per-feature standardisation, fitted on training data only (scikit-learn conventions)."""

from __future__ import annotations

import numpy as np


class Normalizer:
    """z = (x - mean_) / scale_ per feature; ``fit`` learns the statistics, nothing else does."""

    def __init__(self, min_scale: float = 1e-6) -> None:
        self.min_scale = min_scale

    def fit(self, values: np.ndarray) -> "Normalizer":
        """``values`` (N, C) or (..., C); statistics over every axis but the last."""
        flat = np.asarray(values, dtype=np.float64).reshape(-1, np.shape(values)[-1])
        self.mean_ = flat.mean(axis=0)
        self.scale_ = np.maximum(flat.std(axis=0), self.min_scale)
        return self

    def transform(self, values: np.ndarray) -> np.ndarray:
        return ((values - self.mean_) / self.scale_).astype(np.float32)

    def inverse_transform(self, values: np.ndarray) -> np.ndarray:
        return values * self.scale_ + self.mean_

    def to_dict(self) -> dict[str, list[float]]:
        return {"mean": self.mean_.tolist(), "scale": self.scale_.tolist()}

    @classmethod
    def from_dict(cls, data: dict[str, list[float]]) -> "Normalizer":
        normalizer = cls()
        normalizer.mean_ = np.asarray(data["mean"], dtype=np.float64)
        normalizer.scale_ = np.asarray(data["scale"], dtype=np.float64)
        return normalizer
