"""The best trial as a normal checkpoint folder and its configuration as JSON.

The checkpoint is the trial's own (kept by the worker that ran it) when it is on this machine
and unchanged; otherwise (the trial ran on another machine) the trial is trained again with the
same configuration and seed, which gives the same weights.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna
from optuna.trial import FrozenTrial, TrialState

from imureach.atomic import write_json
from imureach.config import to_dict
from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint, CheckpointError, load_checkpoint, save_checkpoint
from imureach.outputs import check_replace, checkpoint_kind
from imureach.tune.objective import TrialSetup

BEST_DIR = "best"  # checkpoint folder, for `imureach evaluate --model` and the streaming predictor
BEST_JSON = "best.json"


@dataclass(frozen=True)
class Exported:
    checkpoint: Path
    config: Path
    trial: FrozenTrial
    source: str  # "trial checkpoint" | "retrained"


def best_trial(study: optuna.Study) -> FrozenTrial:
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not complete:
        raise InputError(f"study {study.study_name!r} has no complete trial yet; run workers on it first "
                         "(`imureach tune worker`)")
    return min(complete, key=lambda t: (t.value, t.number))


def export_best(study: optuna.Study, setup: TrialSetup, out: Path) -> Exported:
    trial = best_trial(study)
    # best/ is this command's own: replaced by a later export, but only by a checkpoint of its kind
    check_replace(out / BEST_DIR, checkpoint_kind(setup.spec.model), overwrite=True, command="tune export")
    checkpoint, source = _kept(trial), "trial checkpoint"
    if checkpoint is None:
        checkpoint, source = _retrain(trial, setup), "retrained"
    path = save_checkpoint(checkpoint, out / BEST_DIR)
    config = _write_json(out / BEST_JSON, _config(study, trial, checkpoint, source))
    return Exported(path, config, trial, source)


def _kept(trial: FrozenTrial) -> Checkpoint | None:
    path = trial.user_attrs.get("checkpoint")
    if not path or not Path(path).is_dir():
        return None
    try:
        checkpoint = load_checkpoint(path)
    except CheckpointError:
        return None
    return checkpoint if checkpoint.weights_hash == trial.user_attrs.get("weights_hash") else None


def _retrain(trial: FrozenTrial, setup: TrialSetup) -> Checkpoint:
    tunable = setup.spec.tunable
    model_config, train_config = tunable.configs(trial.params, setup.spec.feature_set, setup.spec.train_config())
    return tunable.train(setup.dataset, setup.wrist, model_config, train_config, None)


def _config(study: optuna.Study, trial: FrozenTrial, checkpoint: Checkpoint, source: str) -> dict[str, Any]:
    return {
        "study": study.study_name,
        "trial": trial.number,
        "score": trial.value,
        "params": trial.params,
        "model_config": to_dict(checkpoint.model.config),
        "train_config": checkpoint.train_config,
        "metrics": checkpoint.metrics,
        "checkpoint": BEST_DIR,
        "source": source,
    }


def _write_json(path: Path, data: dict[str, Any]) -> Path:
    return write_json(path, data, indent=2)  # atomic: readers see the old file or the new one
