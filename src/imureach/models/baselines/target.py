"""Non-learned and lightly learned target predictors, fitted on the training split.

All predict at the same frames as a target model with window H (t >= H - 1), so their errors
are measured on exactly the same windows.
"""

from __future__ import annotations

import numpy as np

from imureach.errors import InputError
from imureach.sim.reach import minimum_jerk


class MeanTarget:
    """Always the training targets' mean: what the paper's plain LSTM collapsed to."""

    name = "mean_target"

    def __init__(self, window: int = 60) -> None:
        self.window = window

    def fit(self, final_wrist: np.ndarray, wrist_estimates: np.ndarray | None = None) -> "MeanTarget":
        self.mean_ = final_wrist.mean(axis=0)
        return self

    def predict(self, wrist_estimates: np.ndarray) -> np.ndarray:
        out = np.full(wrist_estimates.shape, np.nan, dtype=np.float32)
        out[:, self.window - 1:] = self.mean_
        return out


class MinimumJerk:
    """Fit a minimum-jerk profile (onset, duration, start and end point) to the wrist estimates
    seen so far and predict its end point (Flash & Hogan 1985).

    For each (onset, duration) on a grid the profile is linear in the start and end points, so
    they come from least squares over all frames up to t; the grid point with the smallest
    residual wins. Cumulative sums give every t at once.
    """

    name = "min_jerk"

    def __init__(self, window: int = 60, sample_rate_hz: float = 60.0,
                 onsets_s: np.ndarray | None = None, durations_s: np.ndarray | None = None,
                 ridge: float = 1e-6) -> None:
        self.window = window
        self.sample_rate_hz = sample_rate_hz
        self.onsets_s = np.arange(0.0, 1.0001, 0.05) if onsets_s is None else onsets_s
        self.durations_s = np.arange(0.5, 1.81, 0.1) if durations_s is None else durations_s
        self.ridge = ridge

    def fit(self, final_wrist: np.ndarray, wrist_estimates: np.ndarray | None = None) -> "MinimumJerk":
        return self  # nothing learned: the model is the minimum-jerk law

    def predict(self, wrist_estimates: np.ndarray, chunk: int = 16) -> np.ndarray:
        n_frames = wrist_estimates.shape[1]
        t = np.arange(n_frames) / self.sample_rate_hz
        onset, duration = np.meshgrid(self.onsets_s, self.durations_s, indexing="ij")
        s = minimum_jerk((t - onset.reshape(-1, 1)) / duration.reshape(-1, 1))  # (G, T)
        a, b = 1.0 - s, s
        caa, cab, cbb = (np.cumsum(x, axis=1) for x in (a * a, a * b, b * b))  # (G, T)
        out = np.full(wrist_estimates.shape, np.nan, dtype=np.float32)
        for start in range(0, len(wrist_estimates), chunk):
            p = wrist_estimates[start:start + chunk].astype(np.float64)  # (e, T, 3)
            out[start:start + chunk] = self._predict_chunk(p, a, b, caa, cab, cbb)
        out[:, : self.window - 1] = np.nan
        return out

    def _predict_chunk(self, p, a, b, caa, cab, cbb) -> np.ndarray:
        cap = np.cumsum(a[None, :, :, None] * p[:, None], axis=2)  # (e, G, T, 3)
        cbp = np.cumsum(b[None, :, :, None] * p[:, None], axis=2)
        cpp = np.cumsum(np.sum(p * p, axis=-1), axis=1)[:, None, :]  # (e, 1, T)
        det = caa * cbb - cab**2 + self.ridge  # (G, T)
        start = (cbb[..., None] * cap - cab[..., None] * cbp) / det[..., None]
        end = (caa[..., None] * cbp - cab[..., None] * cap) / det[..., None]
        residual = cpp - np.sum(start * cap + end * cbp, axis=-1)  # (e, G, T): sum |p|^2 - fitted
        best = np.argmin(residual, axis=1)  # (e, T)
        e_idx, t_idx = np.meshgrid(np.arange(p.shape[0]), np.arange(p.shape[1]), indexing="ij")
        return end[e_idx, best, t_idx]


class NearestNeighbour:
    """Template matching (in the spirit of Perez-D'Arpino & Shah 2015): compare the window of
    wrist estimates so far with the same span of every training episode and predict the mean
    target of the ``k`` closest."""

    name = "nearest_neighbour"

    def __init__(self, window: int = 60, k: int = 5) -> None:
        self.window = window
        self.k = k

    def fit(self, final_wrist: np.ndarray, wrist_estimates: np.ndarray | None = None) -> "NearestNeighbour":
        if wrist_estimates is None:
            raise InputError("nearest_neighbour needs the training episodes' wrist estimates")
        self.templates_ = wrist_estimates.astype(np.float32)  # (N, T, 3)
        self.targets_ = final_wrist.astype(np.float32)
        return self

    def predict(self, wrist_estimates: np.ndarray) -> np.ndarray:
        out = np.full(wrist_estimates.shape, np.nan, dtype=np.float32)
        h = self.window
        for end in range(h - 1, wrist_estimates.shape[1]):
            query = wrist_estimates[:, end - h + 1:end + 1].reshape(len(wrist_estimates), -1)
            bank = self.templates_[:, end - h + 1:end + 1].reshape(len(self.templates_), -1)
            distance = (query**2).sum(1)[:, None] + (bank**2).sum(1)[None, :] - 2.0 * query @ bank.T
            nearest = np.argpartition(distance, self.k - 1, axis=1)[:, : self.k]
            out[:, end] = self.targets_[nearest].mean(axis=1)
        return out
