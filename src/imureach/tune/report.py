"""`imureach tune report`: a study as figures (optimisation history, parameter importances, the
per-epoch scores the pruner saw) and a table of its best trials."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import optuna
from optuna.trial import FrozenTrial, TrialState

from imureach.tune.objective import decode
from imureach.viz.tuning import (
    Curve,
    optuna_style,
    plot_curriculum,
    plot_history,
    plot_importances,
    plot_note,
)

TOP = 5  # trials in the table


def best_trials(study: optuna.Study, top: int = TOP) -> list[dict[str, Any]]:
    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    complete = sorted(trials, key=lambda t: (t.value, t.number))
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
    with optuna_style():
        files = [_history(study, out / "optimization_history.png")]
        if _complete_count(study) >= 2:  # importances need results that differ
            files.append(plot_importances(study, out / "param_importances.png"))
        files.append(plot_curriculum(curves(study), study.study_name, out / "curriculum.png"))
    data = {"study": study.study_name, "trials": summary(study), "best": best_trials(study)}
    path = out / "best_trials.json"
    path.write_text(json.dumps(data, indent=2) + "\n")
    return files + [path]


def curves(study: optuna.Study) -> list[Curve]:
    """Per complete or pruned trial, what the pruner saw at each epoch, decoded from its scores."""
    found = []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.PRUNED)):
        epochs = tuple(sorted(trial.intermediate_values))
        scores = [decode(trial.intermediate_values[e]) for e in epochs]
        found.append(Curve(trial.number, trial.state is TrialState.PRUNED, epochs,
                           tuple(f for f, _ in scores), tuple(v for _, v in scores)))
    return found


def _history(study: optuna.Study, path: Path) -> Path:
    if any(t.user_attrs.get("status") == "complete" for t in study.get_trials(deepcopy=False)):
        return plot_history(study, _validation_error, "validation error (mm)", path)
    return plot_note("no trial has completed the curriculum yet", "Optimization History Plot", path)


def _validation_error(trial: FrozenTrial) -> float:
    """A complete trial's validation error, mm; stalled ones are left out of the history plot."""
    return trial.user_attrs["val_mm"] if trial.user_attrs.get("status") == "complete" else math.nan


def _complete_count(study: optuna.Study) -> int:
    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))

