"""How good a cell-posterior model's distribution is: the true cell among its most probable
cells (top-1, top-3) against motion phase, and the share of test targets inside its 50 % and
90 % regions (imureach.models.posterior.mixture) at points of the motion and pooled over them.

Each episode is read at its own phase (its ``onset_s`` and ``motion_end_s``), at the latest frame
whose prediction exists then (the convention of imureach.eval.phase).
"""

from __future__ import annotations

import numpy as np

from imureach.eval.phase import PHASE_PCT, held_errors
from imureach.models.inference import step_inputs
from imureach.models.posterior import predict_distribution
from imureach.models.posterior.mixture import covered
from imureach.models.registry import predict
from imureach.train.data import EpisodeArrays
from imureach.train.posterior import cell_indices

LEVELS = (0.5, 0.9)
COVERAGE_PHASES_PCT = (25.0, 50.0, 75.0, 100.0)


def posterior_scores(checkpoint, arrays: EpisodeArrays, onset_s: np.ndarray | None, end_s: np.ndarray | None,
                     board) -> dict:
    """``{"cells": {...}, "regions": {...}}`` for the split's episodes; without motion labels (a
    recording), the regions pooled over every frame and no phase curve."""
    config = checkpoint.model.config
    estimates = (predict(checkpoint.wrist, arrays.imu, arrays.body_m, session=arrays.donnings)
                 if config.uses_positions else None)
    probs, means, sds = predict_distribution(checkpoint.model, step_inputs(config, arrays.imu, estimates))
    truth = cell_indices(board, config, arrays.target_cell)
    true_p = np.take_along_axis(probs, truth[:, None, None].repeat(probs.shape[1], 1), axis=2)
    rank = (probs > true_p).sum(-1)  # (E, T): 0 where the true cell is the most probable
    rate = checkpoint.sample_rate_hz
    if onset_s is None or end_s is None:
        frames = np.broadcast_to(np.arange(probs.shape[1]), probs.shape[:2])
        inside = _inside(arrays.final_wrist, probs, means, sds, frames)
        return {"regions": {"levels": list(LEVELS), "pooled": _shares(inside.reshape(-1, len(LEVELS)))}}
    times = _phase_times(onset_s, end_s, PHASE_PCT)
    cells = {"phase_pct": list(PHASE_PCT),
             "top1": _mean_over_episodes(held_errors((rank == 0).astype(float), times, rate)),
             "top3": _mean_over_episodes(held_errors((rank < 3).astype(float), times, rate))}
    frames = _frames_at(_phase_times(onset_s, end_s, COVERAGE_PHASES_PCT), rate, probs.shape[1])  # (E, K)
    inside = _inside(arrays.final_wrist, probs, means, sds, frames)  # (E, K, L)
    regions = {"levels": list(LEVELS), "phase_pct": list(COVERAGE_PHASES_PCT),
               "coverage": [_shares(inside[:, k]) for k in range(len(COVERAGE_PHASES_PCT))],
               "pooled": _shares(inside.reshape(-1, len(LEVELS)))}
    return {"cells": cells, "regions": regions}


def _phase_times(onset_s: np.ndarray, end_s: np.ndarray, phases_pct) -> np.ndarray:
    pct = np.asarray(phases_pct, dtype=np.float64)
    return onset_s[:, None] + (end_s - onset_s)[:, None] * pct[None, :] / 100.0


def _frames_at(times_s: np.ndarray, rate_hz: float, n_frames: int) -> np.ndarray:
    """(E, K) the latest frame available at each time (as imureach.eval.phase), within the episode."""
    return np.clip(np.floor(times_s * rate_hz + 1e-6).astype(int) - 1, 0, n_frames - 1)


def _inside(final_wrist_m: np.ndarray, probs, means, sds, frames: np.ndarray) -> np.ndarray:
    """(E, K, L) whether each episode's final wrist lies in its distribution's regions at ``frames``."""
    episodes = np.repeat(np.arange(len(frames)), frames.shape[1])
    at = frames.reshape(-1)
    inside = covered(final_wrist_m[episodes].astype(np.float64), probs[episodes, at].astype(np.float64),
                     means[episodes, at].astype(np.float64), sds[episodes, at].astype(np.float64), LEVELS)
    return inside.reshape(*frames.shape, len(LEVELS))


def _mean_over_episodes(values: np.ndarray) -> list[float | None]:
    """(E, K) -> K means over the episodes with a value (None where none has)."""
    finite = np.isfinite(values)
    sums, counts = np.where(finite, values, 0.0).sum(0), finite.sum(0)
    return [round(float(s / c), 4) if c else None for s, c in zip(sums, counts)]


def _shares(inside: np.ndarray) -> list[float]:
    """(N, L) bool -> the share inside at each level."""
    return [round(float(v), 4) for v in inside.mean(axis=0)]


def top_share(scores: dict, which: str, phase_pct: float) -> float | None:
    """The share of reaches whose true cell is the most probable (``which`` "top1") or among the
    three most probable ("top3") at ``phase_pct`` % of the motion."""
    cells = scores["cells"]
    return cells[which][cells["phase_pct"].index(phase_pct)]
