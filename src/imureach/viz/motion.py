"""Error on each reach's own clock: against motion phase and against the time left before the
motion ends, one line per model or baseline, with the thresholds a robot cares about, and below
each the share of reaches that have a prediction (a window of H samples leaves the first ones
without, and short reaches may end before it is full)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from imureach.viz.figure import plt, save_figure

if TYPE_CHECKING:  # results are read, not computed here: no import of the evaluator's models
    from imureach.eval.evaluate import Evaluation

THRESHOLDS_MM = (87.5, 60.0)  # a palm's breadth, the rendezvous success radius (as eval.phase.GOOD_MM)


def plot_error_over_motion(results: list[Evaluation], path: Path) -> Path:
    """Mean error against motion phase (left) and against time relative to the motion's end (right):
    bold where every reach has a prediction, thin where the mean is over some reaches only; results
    without motion labels are left out."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 6), constrained_layout=True, sharex="col",
                             gridspec_kw={"height_ratios": (3, 1)})
    for r in (r for r in results if r.summary.phase_pct):
        s = r.summary
        color = _curve(axes[:, 0], s.phase_pct, s.by_phase_mean_mm, s.by_phase_covered, r, None)
        _curve(axes[:, 1], s.to_end_s, s.by_to_end_mean_mm, s.by_to_end_covered, r, color)
    for ax in axes[0]:
        for mm, style in zip(THRESHOLDS_MM, ("--", ":")):
            ax.axhline(mm, color="grey", linestyle=style, linewidth=1, label=f"{mm:g} mm")
        ax.set(ylabel="error (mm)", ylim=(0, None))
    for ax in axes[1]:
        ax.set(ylabel="reaches predicted", ylim=(-0.05, 1.05))
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 0].set(title="Error against motion phase", xlim=(0, 100))
    axes[0, 1].set(title="Error against time left before the hand stops")
    axes[1, 0].set(xlabel="motion phase (% of the reach from its onset)")
    axes[1, 1].set(xlabel="time relative to the motion's end (s)")
    for ax in axes[:, 1]:
        ax.axvline(0.0, color="black", linewidth=0.8)
    axes[0, 0].legend(fontsize=8, loc="upper right")  # the errors fall with the phase; "best" is slow on the bands
    return save_figure(fig, path)


def _curve(axes, at: list[float], mean: list[float | None], covered: list[float], r: Evaluation, color) -> str:
    """The mean on ``axes[0]``, the share of reaches predicted on ``axes[1]``; returns the colour."""
    x, share = np.asarray(at, dtype=np.float64), np.asarray(covered, dtype=np.float64)
    y = np.array([np.nan if v is None else v for v in mean])
    style = "-" if r.kind == "target" else "-."
    line, = axes[0].plot(x, np.where(share == 1.0, y, np.nan), style, color=color, linewidth=2,
                         label=f"{r.name} ({r.kind})")
    axes[0].plot(x, y, style, color=line.get_color(), linewidth=0.8, alpha=0.6)
    axes[1].plot(x, share, style, color=line.get_color())
    return line.get_color()
