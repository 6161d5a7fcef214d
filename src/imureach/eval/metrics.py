"""Error summaries in mm, as in the paper's tables and figures.

Conventions: a split's mean error is over all its frames (wrist) or windows (target); the
standard deviation is across episodes of each episode's mean error; error over time is the
mean (and std) across episodes at each frame; heat maps are the mean per target cell.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from imureach.data.board import Board

PAPER_TIMES_S = (1.0, 1.33, 1.65, 2.0)  # the paper's Fig. 10 heat maps


def errors_mm(predicted: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(E, T) Euclidean errors in mm; ``truth`` is (E, T, 3) or (E, 3) (a final position)."""
    truth = truth if truth.ndim == 3 else truth[:, None, :]
    return 1000.0 * np.linalg.norm(predicted.astype(np.float64) - truth, axis=-1)


def frame_at(time_s: float, sample_rate_hz: float, n_frames: int) -> int:
    """Frame whose window ends at ``time_s`` (t = (frame + 1) / rate: 2.0 s is the 120th sample)."""
    return int(np.clip(round(time_s * sample_rate_hz) - 1, 0, n_frames - 1))


@dataclass(frozen=True)
class ErrorSummary:
    mean_mm: float
    std_mm: float  # across episodes
    by_time_mean_mm: list[float | None]  # per frame (None where no prediction)
    by_time_std_mm: list[float | None]
    at_times_mm: dict[str, float]
    heatmaps_mm: dict[str, list[list[float | None]]]  # time -> rows x columns of cell means
    n_episodes: int

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def summarize(errors: np.ndarray, cells: np.ndarray, board: Board, sample_rate_hz: float,
              times_s: tuple[float, ...] = PAPER_TIMES_S) -> ErrorSummary:
    """Summary of (E, T) errors (NaN where a predictor makes no prediction)."""
    valid = np.isfinite(errors)
    per_episode = np.array([errors[e, valid[e]].mean() for e in range(len(errors)) if valid[e].any()])
    with warnings.catch_warnings():  # frames where nothing is predicted give NaN, as intended
        warnings.simplefilter("ignore", RuntimeWarning)
        by_time_mean = np.nanmean(errors, axis=0)
        by_time_std = np.nanstd(errors, axis=0)
    at_times, heatmaps = {}, {}
    for time_s in times_s:
        frame = frame_at(time_s, sample_rate_hz, errors.shape[1])
        at_times[f"{time_s:g}"] = float(np.nanmean(errors[:, frame])) if valid[:, frame].any() else float("nan")
        heatmaps[f"{time_s:g}"] = cell_means(errors[:, frame], cells, board)
    return ErrorSummary(
        mean_mm=float(errors[valid].mean()),
        std_mm=float(per_episode.std()),
        by_time_mean_mm=_listed(by_time_mean),
        by_time_std_mm=_listed(by_time_std),
        at_times_mm=at_times,
        heatmaps_mm=heatmaps,
        n_episodes=int(len(errors)),
    )


def cell_means(values: np.ndarray, cells: np.ndarray, board: Board) -> list[list[float | None]]:
    """rows x columns grid (row 0 first) of the mean of (E,) values per target cell."""
    grid: list[list[float | None]] = [[None] * board.columns for _ in range(board.rows)]
    for cell in np.unique(cells):
        column, row = board.cell_index(str(cell))
        chosen = values[cells == cell]
        chosen = chosen[np.isfinite(chosen)]
        grid[row][column] = float(chosen.mean()) if len(chosen) else None
    return grid


def _listed(values: np.ndarray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in values]
