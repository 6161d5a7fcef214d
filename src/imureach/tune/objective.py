"""The curriculum-aware objective: train one trial, report and prune per epoch, score.

A trial's score is its best validation error (mm, held-out session) when it completes the
reverse curriculum. A trial that does not (disqualified: a stage missed its threshold within
its epoch budget; or out of epochs first) scores behind every complete one, ordered first by
how much of the curriculum it reached, then by its validation error. Per epoch the same score
is reported, so the pruner stops trials that lag behind the others in the curriculum.
"""

from __future__ import annotations

import math
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna
from optuna.distributions import BaseDistribution, CategoricalDistribution, FloatDistribution, IntDistribution

from imureach.data.dataset import Dataset
from imureach.models.checkpoint import Checkpoint, save_checkpoint
from imureach.train.loop import FitResult
from imureach.tune.spec import TuneSpec

STALL_MM = 1e6  # 1 km: above any real error, so it separates the stalled from the complete
FRACTION_RESOLUTION = 1000  # stalled trials are ordered by the admitted fraction, to 0.1 %


def score(status: str, fraction_reached: float, val_mm: float) -> float:
    """Lower is better; every complete trial beats every stalled one."""
    error = min(val_mm, STALL_MM) if math.isfinite(val_mm) else STALL_MM  # a diverged run: the worst error
    if status == "complete":
        return error
    missing = round(FRACTION_RESOLUTION * (1.0 - fraction_reached))
    return STALL_MM * (1 + missing) + error


def decode(value: float) -> tuple[float, float]:
    """(fraction of the curriculum reached, validation error mm) of a score (to 0.1 % of the fraction)."""
    if value < STALL_MM:
        return 1.0, value
    missing = int(value // STALL_MM) - 1
    return 1.0 - missing / FRACTION_RESOLUTION, value - STALL_MM * (1 + missing)


@dataclass(frozen=True)
class TrialSetup:
    """What a worker trains every trial with."""

    spec: TuneSpec
    dataset: Dataset
    wrist: Checkpoint | None  # the target model's wrist model
    out: Path  # this machine's folder for the trials' checkpoints


def suggest(trial: optuna.Trial, space: dict[str, BaseDistribution]) -> dict[str, Any]:
    """Draw every parameter of ``space`` through the trial's public suggest API."""
    params = {}
    for name, d in space.items():
        if isinstance(d, IntDistribution):
            params[name] = trial.suggest_int(name, d.low, d.high, step=d.step, log=d.log)
        elif isinstance(d, FloatDistribution):
            params[name] = trial.suggest_float(name, d.low, d.high, step=d.step, log=d.log)
        elif isinstance(d, CategoricalDistribution):
            params[name] = trial.suggest_categorical(name, d.choices)
        else:
            raise TypeError(f"search space {name!r}: unsupported distribution {type(d).__name__}")
    return params


def run_trial(trial: optuna.Trial, setup: TrialSetup) -> float:
    """Train the trial's configuration once, reporting its score after every epoch; returns the final score.

    The training loop calls back after each epoch (``EpochReport``), so the pruner sees every
    epoch and a pruned trial stops where it stands, with its metrics recorded.
    """
    spec, tunable = setup.spec, setup.spec.tunable
    model_config, train_config = tunable.configs(suggest(trial, tunable.space), spec.feature_set,
                                                 spec.train_config())
    report = EpochReport(trial, train_config.epochs)
    checkpoint = tunable.train(setup.dataset, setup.wrist, model_config, train_config, report)
    _record(trial, checkpoint, len(checkpoint.history))
    if report.pruned_at is not None:
        raise optuna.TrialPruned(f"pruned at epoch {report.pruned_at} (score {report.value:.1f})")
    folder = setup.out / "trials" / trial.study.study_name  # studies may share an output folder
    path = save_checkpoint(checkpoint, folder / str(trial.number))
    trial.set_user_attr("checkpoint", str(path.resolve()))
    trial.set_user_attr("weights_hash", checkpoint.weights_hash)
    metrics = checkpoint.metrics
    return score(metrics["status"], metrics["fraction_reached"], metrics["val_mm"])


class EpochReport:
    """The training loop's epoch hook for one trial: reports the epoch's score and stops the run
    when the pruner says so (never on the last epoch, nor once the run is disqualified: it ends)."""

    def __init__(self, trial: optuna.Trial, epochs: int) -> None:
        self.trial, self.epochs = trial, epochs
        self.value = math.nan  # the last score reported
        self.pruned_at: int | None = None

    def __call__(self, epoch: int, result: FitResult) -> bool:
        self.value = score(result.status, result.fraction_reached, result.best_val_mm)
        self.trial.report(self.value, epoch)
        if epoch < self.epochs and result.status != "disqualified" and self.trial.should_prune():
            self.pruned_at = epoch
        return self.pruned_at is not None


def _record(trial: optuna.Trial, checkpoint: Checkpoint, epochs: int) -> None:
    metrics = checkpoint.metrics
    for key in ("status", "fraction_reached", "val_mm"):
        trial.set_user_attr(key, metrics[key])
    trial.set_user_attr("epochs", epochs)
    trial.set_user_attr("parameter_count", checkpoint.parameter_count)
    trial.set_user_attr("host", socket.gethostname())
