"""Out-of-fold wrist estimates: the target model's training inputs as the wrist model makes them at run time.

The wrist model estimates the sessions it trained on far better than a new donning (about 26 mm
against 75 mm on the default campaign), so a target model trained on its in-sample estimates learns
to trust inputs better than any it meets. Here the training sessions are dealt into K folds; for
each fold a wrist model of the given checkpoint's kind and configs trains on the other folds and
estimates that fold's episodes, so that every training episode's estimate comes from a model that
never saw its session. Every fold model selects its epoch on the target model's validation sessions,
which none of them trains on; each validation session is estimated by one fold model, dealt in turn,
so validation inputs are out of sample as well (as the given wrist model's are, which selected its
epoch on held-out sessions too). The given wrist model stays the one that runs at test and run time.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from imureach.config import from_dict
from imureach.data.dataset import Dataset
from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint
from imureach.models.inference import predict_wrist
from imureach.train.armvec import train_armvec
from imureach.train.data import EpisodeArrays
from imureach.train.wrist import WristTrainConfig, train_wrist

# the wrist kinds whose training can be rerun on a fold's sessions, and their training functions
RETRAINABLE = {"wrist": train_wrist, "armvec": train_armvec}


@dataclass(frozen=True)
class FoldEstimates:
    """Out-of-fold wrist estimates of the training and validation episodes, and how they were made."""

    train: np.ndarray  # (E_train, T, 3) float32 m, board frame, train episodes' order
    val: np.ndarray  # (E_val, T, 3) float32 m, board frame
    report: dict[str, Any]  # JSON-ready: folds, their sessions and errors (mm)


def retrain_wrist(wrist: Checkpoint, dataset: Dataset, val_sessions: int, progress: bool) -> Checkpoint:
    """A wrist model of ``wrist``'s kind, model config and training config, trained anew on
    ``dataset``'s training split; it holds out the last ``val_sessions`` sessions to select its epoch."""
    train = RETRAINABLE.get(wrist.kind)
    if train is None:
        raise InputError(f"out-of-fold wrist estimates retrain the wrist model, and a {wrist.kind!r} wrist model "
                         f"cannot be retrained here (kinds {', '.join(RETRAINABLE)}); train the target model on "
                         "in-sample estimates (oof_folds=0)")
    config = from_dict(WristTrainConfig, wrist.train_config, "wrist model's train_config")
    return train(dataset, wrist.model.config, dataclasses.replace(config, val_sessions=val_sessions),
                 progress=progress)


def deal_folds(train: EpisodeArrays, folds: int) -> np.ndarray:
    """(E,) int: each episode's fold. Sessions, ordered by participant then session, are dealt in
    turn, so each participant's sessions spread over the folds and a fold never splits a session."""
    keys = np.unique(np.stack([train.participant.astype(str), train.session.astype(str)], axis=1), axis=0)
    sessions = sorted(keys.tolist(), key=lambda key: (key[0], int(key[1])))
    if not 2 <= folds <= len(sessions):
        raise InputError(f"out-of-fold wrist estimates: {folds} folds need at least {folds} training sessions besides "
                         f"the validation sessions, and there are {len(sessions)}; use fewer folds (oof_folds) or "
                         "simulate more sessions (--train-sessions)")
    _check_every_body_in_every_fold(train, sessions)
    fold_of = {int(session): i % folds for i, (_, session) in enumerate(sessions)}
    return np.array([fold_of[int(s)] for s in train.session], dtype=np.int64)


def _check_every_body_in_every_fold(train: EpisodeArrays, sessions: list[list[str]]) -> None:
    """With several participants each fold model must train on every body: two sessions each at least."""
    people, counts = np.unique([person for person, _ in sessions], return_counts=True)
    few = [str(person) for person, count in zip(people, counts) if count < 2]
    if len(people) > 1 and few:
        raise InputError(f"out-of-fold wrist estimates need 2 training sessions of each participant besides the "
                         f"validation sessions (so that every fold model trains on every body); {', '.join(few)} "
                         "have 1; simulate more sessions (--train-sessions) or use in-sample estimates (oof_folds=0)")


def fold_estimates(dataset: Dataset, wrist: Checkpoint, train: EpisodeArrays, val: EpisodeArrays, folds: int,
                   val_sessions: int, progress: bool) -> FoldEstimates:
    """Out-of-fold estimates of ``train``'s and ``val``'s episodes (the training split's sessions,
    split by ``split_by_session(..., val_sessions)``) from ``folds`` retrained wrist models."""
    fold, val_model = deal_folds(train, folds), _deal_validation(val.session, folds)
    val_fold = np.array([val_model[int(s)] for s in val.session], dtype=np.int64)
    estimates = np.zeros(train.wrist.shape, dtype=np.float32)
    val_estimates = np.zeros(val.wrist.shape, dtype=np.float32)
    reports = []
    for k in range(folds):
        held_out = fold == k
        kept = _sessions(train.session[~held_out])
        if progress:
            print(f"out-of-fold wrist estimates: fold {k + 1}/{folds}, sessions {_sessions(train.session[held_out])}, "
                  f"from a wrist model trained on sessions {kept}", flush=True)
        model = retrain_wrist(wrist, training_sessions(dataset, kept + _sessions(val.session)), val_sessions, progress)
        torso = None if train.torso is None else train.torso[held_out]
        estimates[held_out] = predict_wrist(model, train.imu[held_out], train.body_m[held_out], torso=torso,
                                            session=train.donnings[held_out])
        val_estimate = predict_wrist(model, val.imu, val.body_m, torso=val.torso, session=val.donnings)
        val_estimates[val_fold == k] = val_estimate[val_fold == k]
        reports.append({"sessions": _sessions(train.session[held_out]), "train_sessions": kept,
                        "val_sessions": model.metrics.get("validation_sessions"),
                        "val_mm": error_mm(val_estimate, val.wrist),
                        "fold_mm": error_mm(estimates[held_out], train.wrist[held_out])})
    report = {"mode": "out_of_fold", "folds": reports, "train_mm": error_mm(estimates, train.wrist),
              "val_mm": error_mm(val_estimates, val.wrist),
              "val_estimated_by": {str(session): k for session, k in val_model.items()}}
    return FoldEstimates(estimates, val_estimates, report)


def _deal_validation(session: np.ndarray, folds: int) -> dict[int, int]:
    """The fold model that estimates each validation session: dealt in turn, one model per session."""
    return {int(s): i % folds for i, s in enumerate(np.unique(session))}


def training_sessions(dataset: Dataset, sessions: list[int]) -> Dataset:
    """The dataset's training split, only the episodes of ``sessions``: what a fold model trains on."""
    table = dataset.table
    wanted = pa.array(sessions, type=table.schema.field("session").type)
    keep = pc.and_(pc.equal(table.column("split"), "train"), pc.is_in(table.column("session"), value_set=wanted))
    return Dataset(dataset.meta, table.filter(keep))


def error_mm(estimates: np.ndarray, wrist: np.ndarray) -> float:
    """Mean distance (mm) of (..., 3) m estimates to the wrist marker over every frame."""
    return float(1000.0 * np.linalg.norm(estimates.astype(np.float64) - wrist, axis=-1).mean())


def _sessions(session: np.ndarray) -> list[int]:
    return [int(s) for s in np.unique(session)]
