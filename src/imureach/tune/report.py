"""`imureach tune report`: a study as figures (optimisation history, parameter importances, the
per-epoch scores the pruner saw) and a table of its best trials."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import optuna  # noqa: E402
import optuna.visualization.matplotlib as plots  # noqa: E402
from optuna.exceptions import ExperimentalWarning  # noqa: E402
from optuna.importance import PedAnovaImportanceEvaluator  # noqa: E402
from optuna.trial import FrozenTrial, TrialState  # noqa: E402

from imureach.tune.objective import decode  # noqa: E402

TOP = 5  # trials in the table


def best_trials(study: optuna.Study, top: int = TOP) -> list[dict[str, Any]]:
    complete = sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: (t.value, t.number))
    return [_row(t) for t in complete[:top]]


def _row(trial: FrozenTrial) -> dict[str, Any]:
    attrs = trial.user_attrs
    seconds = (trial.datetime_complete - trial.datetime_start).total_seconds() if trial.datetime_complete else None
    return {"trial": trial.number, "score": trial.value, "val_mm": attrs.get("val_mm"), "status": attrs.get("status"),
            "fraction_reached": attrs.get("fraction_reached"), "epochs": attrs.get("epochs"),
            "parameter_count": attrs.get("parameter_count"), "seconds": seconds, "default": attrs.get("default", False),
            "params": trial.params}


def summary(study: optuna.Study) -> dict[str, int]:
    trials = study.get_trials(deepcopy=False)
    return {state.name.lower(): sum(t.state is state for t in trials) for state in TrialState}


def table(rows: list[dict[str, Any]]) -> list[str]:
    lines = [f"{'trial':>5}  {'val mm':>8}  {'curriculum':>10}  {'params':>9}  configuration"]
    for row in rows:
        params = ", ".join(f"{k}={_short(v)}" for k, v in row["params"].items())
        mark = " (default)" if row["default"] else ""
        lines.append(f"{row['trial']:>5}  {row['val_mm']:>8.1f}  {row['status']:>10}  {row['parameter_count']:>9}  "
                     f"{params}{mark}")
    return lines


def _short(value: Any) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def write_report(study: optuna.Study, out: Path) -> list[Path]:
    """PNG figures and ``best_trials.json`` in ``out``; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    files = []
    # Optuna's plots switch matplotlib to its ggplot style: keep that inside the report
    with warnings.catch_warnings(), plt.style.context("ggplot"):
        warnings.simplefilter("ignore", ExperimentalWarning)
        files.append(_save(_history(study), out / "optimization_history.png"))
        if _complete_count(study) >= 2:  # importances need results that differ
            files.append(_save(plots.plot_param_importances(study, evaluator=PedAnovaImportanceEvaluator()),
                               out / "param_importances.png"))
        files.append(plot_curriculum(study, out / "curriculum.png"))
    data = {"study": study.study_name, "trials": summary(study), "best": best_trials(study)}
    path = out / "best_trials.json"
    path.write_text(json.dumps(data, indent=2) + "\n")
    return files + [path]


def plot_curriculum(study: optuna.Study, path: Path) -> Path:
    """Per trial and epoch, what the pruner saw: the share of the curriculum admitted, then the
    validation error once the curriculum is complete."""
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for trial in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)):
        epochs = sorted(trial.intermediate_values)
        fraction, error = zip(*(decode(trial.intermediate_values[e]) for e in epochs)) if epochs else ((), ())
        style = {"linestyle": "--" if trial.state is TrialState.PRUNED else "-", "marker": ".", "alpha": 0.8}
        top.plot(epochs, fraction, **style)
        done = [(e, v) for e, f, v in zip(epochs, fraction, error) if f >= 1.0]
        if done:
            bottom.plot(*zip(*done), label=f"{trial.number}", **style)
    top.set_ylabel("share of the curriculum")
    bottom.set_ylabel("best validation (mm)")
    bottom.set_xlabel("epoch (dashed: pruned)")
    top.set_title(f"study {study.study_name}: per-epoch progress of each trial")
    figure.align_ylabels()
    figure.tight_layout()
    return _save(top, path)


def _history(study: optuna.Study):
    if any(t.user_attrs.get("status") == "complete" for t in study.get_trials(deepcopy=False)):
        return plots.plot_optimization_history(study, target=_validation_error, target_name="validation error (mm)")
    _, axes = plt.subplots()
    axes.text(0.5, 0.5, "no trial has completed the curriculum yet", ha="center", va="center")
    axes.set_title("Optimization History Plot")
    return axes


def _validation_error(trial: FrozenTrial) -> float:
    """A complete trial's validation error, mm; stalled ones are left out of the history plot."""
    return trial.user_attrs["val_mm"] if trial.user_attrs.get("status") == "complete" else math.nan


def _complete_count(study: optuna.Study) -> int:
    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def _save(axes, path: Path) -> Path:
    figure = axes.figure
    figure.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(figure)
    return path
