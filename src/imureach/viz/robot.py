"""Figures of the rendezvous study: distributions of final distance and waiting time, and a few
trials as a sequence of frames (robot, arm, predicted and true target)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imureach.robot.panda import Panda, link_points
from imureach.robot.study import ROBOTS, StudyConfig, Trial
from imureach.sim.reaches import Reaches
from imureach.viz.figure import plt, save_figure

COLOURS = {"predictive": "tab:blue", "reactive": "tab:orange"}


def plot_distributions(trials: list[Trial], config: StudyConfig, path: Path) -> Path:
    """Histograms per robot: distance at the end of the window (mm) and waiting time (s)."""
    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
    finals = np.array([t.final_mm for t in trials])
    bins = np.linspace(0, max(200.0, float(np.percentile(finals, 98))), 30)
    for robot in ROBOTS:
        mine = [t for t in trials if t.robot == robot]
        left.hist([min(t.final_mm, bins[-1]) for t in mine], bins=bins, alpha=0.55, color=COLOURS[robot],
                  label=robot)
        waits = [t.wait_s for t in mine if t.wait_s is not None]
        right.hist(waits, bins=np.linspace(0, config.window_s, 21), alpha=0.55, color=COLOURS[robot],
                   label=f"{robot} ({len(waits)}/{len(mine)} arrived)")
    left.axvline(config.success_mm, color="k", linestyle="--", linewidth=1)
    left.set(xlabel="robot hand to wrist at the window's end (mm)", ylabel="trials")
    right.set(xlabel="waiting time after the motion's end (s)", ylabel="trials")
    left.legend(loc="upper right")  # most trials end near the wrist, on the left
    right.legend(loc="upper right")
    figure.tight_layout()
    return save_figure(figure, path)


def plot_trial_frames(panda: Panda, trials: list[tuple[Reaches, Trial]], path: Path, frames: int = 5) -> Path:
    """One row per trial, ``frames`` columns from the start to the window's end, seen from the
    side (board y to the right, towards the robot; z up; the person on the left): robot links
    (grey), arm (shoulder-elbow-wrist, green), the newest prediction (blue x), the true final
    wrist (black circle), the robot's hand (red square), the board plane y = 0 (dotted)."""
    figure, axes = plt.subplots(len(trials), frames, figsize=(2.6 * frames, 2.6 * len(trials)), squeeze=False)
    for row, (reaches, trial) in enumerate(trials):
        cycles = len(trial.tcp_m)
        for column, k in enumerate(np.linspace(0, cycles - 1, frames).round().astype(int)):
            _draw_frame(axes[row, column], panda, reaches, trial, k)
        label = f"{trial.participant} {trial.robot}\nreach {trial.reach} ({trial.cell})"
        axes[row, 0].set_ylabel(label, fontsize=8)
    figure.tight_layout()
    return save_figure(figure, path)


def _draw_frame(ax, panda: Panda, reaches: Reaches, trial: Trial, k: int) -> None:
    rate = reaches.sample_rate_hz
    frame = min(k + 1, reaches.wrist.shape[1] - 1)  # the wrist sample at the state's time, (k + 1) / rate
    links = link_points(panda, trial.q[k])
    ax.plot(links[:, 1], links[:, 2], "-o", color="0.5", markersize=2, linewidth=2)
    arm = np.stack([reaches.shoulder[trial.reach, frame], reaches.elbow[trial.reach, frame],
                    reaches.wrist[trial.reach, frame]])
    ax.plot(arm[:, 1], arm[:, 2], "-o", color="tab:green", markersize=3, linewidth=2)
    final = reaches.wrist[trial.reach, -1]
    ax.plot(final[1], final[2], "o", mfc="none", mec="k", markersize=9)
    if np.isfinite(trial.predicted_m[k, 0]):
        ax.plot(trial.predicted_m[k, 1], trial.predicted_m[k, 2], "x", color="tab:blue", markersize=8)
    ax.plot(trial.tcp_m[k, 1], trial.tcp_m[k, 2], "s", color="tab:red", markersize=5)
    distance = 1000 * np.linalg.norm(trial.tcp_m[k] - reaches.wrist[trial.reach, frame])
    ax.set_title(f"t = {(k + 1) / rate:.2f} s, {distance:.0f} mm", fontsize=8)
    ax.plot([0.0, 0.0], [-0.30, 0.30], ":", color="0.6")
    ax.set(xlim=(-0.55, 0.65), ylim=(-0.75, 0.5), aspect="equal", xticks=[], yticks=[])
