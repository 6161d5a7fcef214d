"""Figures of a tuning study: Optuna's optimisation history and parameter importances, and the
per-epoch progress the pruner saw. Draw them inside ``optuna_style()``."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import optuna
import optuna.visualization.matplotlib as plots
from optuna.exceptions import ExperimentalWarning
from optuna.importance import PedAnovaImportanceEvaluator
from optuna.trial import FrozenTrial

from imureach.viz.figure import plt, save_figure


@dataclass(frozen=True)
class Curve:
    """One trial's per-epoch progress: the share of the curriculum admitted (0-1) and the best
    validation error so far (mm), at each reported epoch."""

    trial: int
    pruned: bool
    epochs: tuple[int, ...]
    fraction: tuple[float, ...]
    error_mm: tuple[float, ...]


@contextmanager
def optuna_style() -> Iterator[None]:
    """Optuna's plots switch matplotlib to its ggplot style globally: keep that inside the block."""
    with warnings.catch_warnings(), plt.style.context("ggplot"):
        warnings.simplefilter("ignore", ExperimentalWarning)
        yield


def plot_history(study: optuna.Study, target: Callable[[FrozenTrial], float], target_name: str,
                 path: Path) -> Path:
    """Optuna's optimisation history of ``target`` (NaN leaves a trial out)."""
    axes = plots.plot_optimization_history(study, target=target, target_name=target_name)
    return save_figure(axes.figure, path, crop=True)


def plot_note(text: str, title: str, path: Path) -> Path:
    """A figure that says why there is nothing to draw yet."""
    figure, axes = plt.subplots()
    axes.text(0.5, 0.5, text, ha="center", va="center")
    axes.set_title(title)
    return save_figure(figure, path, crop=True)


def plot_importances(study: optuna.Study, path: Path) -> Path:
    """Parameter importances (PED-ANOVA); needs at least two complete trials."""
    axes = plots.plot_param_importances(study, evaluator=PedAnovaImportanceEvaluator())
    return save_figure(axes.figure, path, crop=True)


def plot_curriculum(curves: list[Curve], study_name: str, path: Path) -> Path:
    """Per trial and epoch: the share of the curriculum admitted, then the validation error once
    the curriculum is complete (dashed: pruned trials)."""
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for curve in curves:
        style = {"linestyle": "--" if curve.pruned else "-", "marker": ".", "alpha": 0.8}
        top.plot(curve.epochs, curve.fraction, **style)
        done = [(e, v) for e, f, v in zip(curve.epochs, curve.fraction, curve.error_mm) if f >= 1.0]
        if done:
            bottom.plot(*zip(*done), label=f"{curve.trial}", **style)
    top.set_ylabel("share of the curriculum")
    bottom.set_ylabel("best validation (mm)")
    bottom.set_xlabel("epoch (dashed: pruned)")
    top.set_title(f"study {study_name}: per-epoch progress of each trial")
    figure.align_ylabels()
    figure.tight_layout()
    return save_figure(figure, path, crop=True)
