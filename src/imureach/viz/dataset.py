"""Figures of a dataset: one episode (hand path in 3-D, the 18 channels) and target coverage."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imureach.data.board import Board
from imureach.data.dataset import Dataset
from imureach.data.schema import AXES, BANDS, MARKER_COLUMNS, SENSORS, TARGET_COLUMNS
from imureach.errors import InputError
from imureach.viz.figure import plt, save_figure

SENSOR_LABELS = {"gyro": "gyroscope (rad/s)", "accel": "accelerometer (m/s²)", "mag": "magnetometer (µT)"}
AXIS_COLOURS = {"x": "tab:red", "y": "tab:green", "z": "tab:blue"}


def _episode_row(dataset: Dataset, episode: int) -> int:
    matches = np.flatnonzero(dataset.episodes().episode_index == episode)
    if not len(matches):
        ids = dataset.episodes().episode_index
        raise InputError(f"episode {episode} not in dataset (episode_index runs {ids.min()}..{ids.max()})")
    return int(matches[0])


def draw_board(ax, board: Board) -> None:
    """The board's cell grid in the plane y = 0 of a 3-D axis."""
    half_w, half_h = board.width_m / 2, board.height_m / 2
    xs, zs = np.meshgrid([-half_w, half_w], [-half_h, half_h])
    ax.plot_surface(xs, np.zeros_like(xs), zs, color="wheat", alpha=0.35, shade=False)
    for x in np.linspace(-half_w, half_w, board.columns + 1):
        ax.plot([x, x], [0, 0], [-half_h, half_h], color="0.7", lw=0.6)
    for z in np.linspace(-half_h, half_h, board.rows + 1):
        ax.plot([-half_w, half_w], [0, 0], [z, z], color="0.7", lw=0.6)


def plot_episode(dataset: Dataset, episode: int, path: str | Path) -> Path:
    """PNG of one episode: arm and hand path in 3-D over the board, and all 18 channels."""
    row = _episode_row(dataset, episode)
    info = dataset.episodes()
    markers = dataset.frames(MARKER_COLUMNS)[row].reshape(-1, 3, 3)  # (T, marker, xyz)
    target = dataset.frames(TARGET_COLUMNS)[row, 0]
    time = dataset.frames(("timestamp",))[row, :, 0]
    fig = plt.figure(figsize=(15, 8), constrained_layout=True)
    grid = fig.add_gridspec(len(SENSORS), 3, width_ratios=[1.3, 1, 1])
    ax3d = fig.add_subplot(grid[:, 0], projection="3d")
    _draw_reach(ax3d, dataset.meta.board, markers, target, time)
    ax3d.set_title(
        f"episode {episode}: {info.participant[row]}, {info.split[row]}, session {info.session[row]}, "
        f"cell {info.target_cell[row]}"
    )
    for column, band in enumerate(BANDS):
        for r, sensor in enumerate(SENSORS):
            ax = fig.add_subplot(grid[r, column + 1])
            values = dataset.frames(tuple(f"{band}_{sensor}_{a}" for a in AXES))[row]
            for i, axis in enumerate(AXES):
                ax.plot(time, values[:, i], color=AXIS_COLOURS[axis], lw=1, label=axis)
            _mark_motion(ax, dataset, row)
            ax.set_title(f"{band.replace('_', ' ')} {SENSOR_LABELS[sensor]}", fontsize=9)
            ax.tick_params(labelsize=7)
            if r == len(SENSORS) - 1:
                ax.set_xlabel("time (s)")
            if r == 0 and column == 0:
                ax.legend(fontsize=7, ncol=3, loc="upper left")
    return save_figure(fig, path)


def _draw_reach(ax, board: Board, markers: np.ndarray, target: np.ndarray, time: np.ndarray) -> None:
    draw_board(ax, board)
    shoulder, elbow, wrist = markers[:, 0], markers[:, 1], markers[:, 2]
    for k in np.linspace(0, len(time) - 1, 7).astype(int):
        arm = np.stack([shoulder[k], elbow[k], wrist[k]])
        shade = plt.cm.viridis(k / (len(time) - 1))
        ax.plot(arm[:, 0], arm[:, 1], arm[:, 2], "-o", color=shade, lw=2, ms=3)
    # schematic body: trunk below the shoulder at rest, head above the neck
    neck = shoulder[0]
    ax.plot([neck[0]] * 2, [neck[1]] * 2, [neck[2], neck[2] - 0.5], color="0.4", lw=4, alpha=0.5)
    ax.scatter([neck[0]], [neck[1]], [neck[2] + 0.2], s=300, color="0.6", alpha=0.5)
    ax.plot(wrist[:, 0], wrist[:, 1], wrist[:, 2], color="0.3", lw=0.8)
    scatter = ax.scatter(wrist[:, 0], wrist[:, 1], wrist[:, 2], c=time, cmap="viridis", s=6)
    ax.scatter(*target, marker="*", s=200, color="crimson", label="target")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect((1, 1, 1))
    centre = np.concatenate([markers.reshape(-1, 3), [[0, 0, 0]]]).mean(axis=0)
    span = 0.5
    ax.set(xlim=(centre[0] - span, centre[0] + span), ylim=(centre[1] - span, centre[1] + span),
           zlim=(centre[2] - span, centre[2] + span))
    ax.view_init(elev=15, azim=-60)  # from behind the person's right, looking at the board
    ax.legend(loc="upper left")
    plt.colorbar(scatter, ax=ax, shrink=0.5, label="time (s)")


def _mark_motion(ax, dataset: Dataset, row: int) -> None:
    for name, style in (("onset_s", "--"), ("motion_end_s", ":")):
        if dataset.has(name):
            ax.axvline(dataset.frames((name,))[row, 0, 0], color="0.3", ls=style, lw=0.8)


def plot_coverage(dataset: Dataset, path: str | Path) -> Path:
    """PNG of every target on the board, per split, with the count per cell."""
    board = dataset.meta.board
    info = dataset.episodes()
    targets = dataset.frames(TARGET_COLUMNS)[:, 0]
    splits = len(dataset.meta.splits)
    fig, axes = plt.subplots(1, splits, figsize=(6 * splits, 5), squeeze=False)
    for ax, split in zip(axes[0], dataset.meta.splits):
        chosen = info.split == split
        counts = np.zeros((board.rows, board.columns))
        for cell in info.target_cell[chosen]:
            column, r = board.cell_index(cell)
            counts[r, column] += 1
        extent = (-board.width_m / 2, board.width_m / 2, -board.height_m / 2, board.height_m / 2)
        image = ax.imshow(counts, origin="lower", extent=extent, cmap="Blues", alpha=0.6)
        ax.scatter(targets[chosen, 0], targets[chosen, 2], s=4, color="k")
        for column in range(board.columns):
            for r in range(board.rows):
                x = (column + 0.5) * board.cell_size_m - board.width_m / 2
                z = (r + 0.5) * board.cell_size_m - board.height_m / 2
                ax.text(x - 0.45 * board.cell_size_m, z + 0.45 * board.cell_size_m,
                        f"{chr(65 + column)}{r}: {int(counts[r, column])}", ha="left", va="top", fontsize=6,
                        color="crimson", bbox={"facecolor": "white", "alpha": 0.7, "lw": 0, "pad": 0.5})
        ax.set_xticks(np.linspace(extent[0], extent[1], board.columns + 1))
        ax.set_yticks(np.linspace(extent[2], extent[3], board.rows + 1))
        ax.grid(color="0.5", lw=0.5)
        ax.set_title(f"{split}: {int(chosen.sum())} targets")
        ax.set_xlabel("board x (m)")
        ax.set_ylabel("board z (m)")
        plt.colorbar(image, ax=ax, shrink=0.8, label="reaches per cell")
    return save_figure(fig, path)
