"""Evaluation figures: error over time, over window length, and over the board."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from imureach.data.board import Board
from imureach.viz.figure import plt, save_figure

if TYPE_CHECKING:  # results are read, not computed here: no import of the evaluator's models
    from imureach.eval.evaluate import Evaluation


def plot_error_over_time(results: list[Evaluation], sample_rate_hz: float, path: Path) -> Path:
    """Mean (and std band) target error against time in the motion (the paper's Fig. 8)."""
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    for r in results:
        mean = np.array([np.nan if v is None else v for v in r.summary.by_time_mean_mm])
        std = np.array([np.nan if v is None else v for v in r.summary.by_time_std_mm])
        t = (np.arange(len(mean)) + 1) / sample_rate_hz
        line, = ax.plot(t, mean, label=f"{r.name} ({r.summary.mean_mm:.0f} mm)")
        if r.kind == "target" and not r.name.startswith("mean"):
            ax.fill_between(t, mean - std, mean + std, color=line.get_color(), alpha=0.12)
    ax.set(xlabel="time in the episode (s)", ylabel="error (mm)", title="Target prediction error over time")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")  # the errors fall over the episode; "best" is slow on the bands
    return save_figure(fig, path)


def plot_error_vs_window(results: list[Evaluation], path: Path) -> Path:
    """Mean +/- std target error against window length H (the paper's Fig. 7)."""
    ordered = sorted(results, key=lambda r: r.info["window"])
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    windows = [r.info["window"] for r in ordered]
    ax.errorbar(windows, [r.summary.mean_mm for r in ordered], yerr=[r.summary.std_mm for r in ordered],
                marker="o", capsize=3)
    ax.set(xlabel="window length H (samples)", ylabel="target error (mm)",
           title="Error against window length")
    ax.grid(alpha=0.3)
    return save_figure(fig, path)


def plot_heatmaps(result: Evaluation, board: Board, path: Path) -> Path:
    """Mean error per board cell at each evaluated time (the paper's Fig. 9 and Fig. 10)."""
    times = list(result.summary.heatmaps_mm)
    grids = [np.array([[np.nan if v is None else v for v in row] for row in result.summary.heatmaps_mm[t]])
             for t in times]
    top = np.nanmax([np.nanmax(g) for g in grids])
    fig, axes = plt.subplots(1, len(times), figsize=(4.2 * len(times), 3.8), constrained_layout=True,
                             squeeze=False)
    for ax, t, grid in zip(axes[0], times, grids):
        image = ax.imshow(grid, origin="lower", cmap="magma_r", vmin=0, vmax=top)
        for row in range(board.rows):
            for column in range(board.columns):
                if np.isfinite(grid[row, column]):
                    ax.text(column, row, f"{grid[row, column]:.0f}", ha="center", va="center", fontsize=7,
                            color="white" if grid[row, column] > 0.6 * top else "black")
        ax.set_xticks(range(board.columns), [chr(65 + c) for c in range(board.columns)])
        ax.set_yticks(range(board.rows), [str(r) for r in range(board.rows)])
        ax.set_title(f"t = {t} s: {result.summary.at_times_mm[t]:.1f} mm")
    fig.suptitle(f"{result.name}: mean error per cell (mm)")
    fig.colorbar(image, ax=axes[0].tolist(), shrink=0.8, label="mm")
    return save_figure(fig, path)
