"""The study as a queue of exactly ``trials`` trials, shared by any number of workers.

The study is created once, with its trials enqueued (WAITING). Workers only ever take a
waiting trial (an atomic WAITING -> RUNNING change in every storage), never create one, so
however many workers run at once the study ends with exactly ``trials`` finished trials.
A worker that dies leaves its trial RUNNING; the next worker to look fails it and enqueues
the same parameters again: at most that trial's work is lost. A trial is stale when its
owner's process is gone from this machine, or when it has not sent a heartbeat for
``grace_s`` (a worker on another machine).
"""

from __future__ import annotations

import dataclasses
import os
import socket
import time

import optuna
from optuna.exceptions import DuplicatedStudyError, UpdateFinishedTrialError
from optuna.storages import BaseStorage
from optuna.trial import FrozenTrial, TrialState

from imureach.errors import InputError
from imureach.tune.spec import TuneSpec, spec_of, store_spec
from imureach.tune.storage import study_names

OWNER = "imureach.owner"  # system attribute: {"host", "pid"} of the worker running the trial
HEARTBEAT = "imureach.heartbeat"  # system attribute: the worker's last sign of life, s since the epoch
ZONE_SPREAD_S = 26 * 3600.0  # UTC-12 to UTC+14: the most two machines' local times differ
MAX_RETRIES = 3  # a trial interrupted this often is given up
FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)
RESERVED = FINISHED + (TrialState.RUNNING, TrialState.WAITING)


def create_or_resume(storage: BaseStorage, name: str, spec: TuneSpec) -> tuple[optuna.Study, bool]:
    """Create the study with its queue, or reopen the same one; True if created."""
    try:
        study = optuna.create_study(storage=storage, study_name=name, direction="minimize", load_if_exists=False)
    except DuplicatedStudyError:
        study = optuna.load_study(study_name=name, storage=storage)
        existing = _check_same(study, spec)
        reserved = sum(count(storage, name, RESERVED).values())
        if spec.trials < reserved:  # finished or running trials cannot be taken back
            raise InputError(f"--trials can only grow: study {name!r} already has {reserved} trials queued or "
                             f"finished; resume it with --trials {reserved} or more")
        if existing.trials != spec.trials:  # a rerun with a larger --trials extends the study
            store_spec(study, dataclasses.replace(existing, trials=spec.trials))
        recover_stale(study, storage)
        top_up(study, storage, spec.trials)
        return study, False
    store_spec(study, spec)
    study.enqueue_trial(spec.tunable.default, user_attrs={"default": True})  # the search starts from the defaults
    top_up(study, storage, spec.trials)
    return study, True


def _check_same(study: optuna.Study, spec: TuneSpec) -> TuneSpec:
    existing = spec_of(study)
    for key in ("model", "data_hash", "wrist_hash", "feature_set", "seed", "train"):
        if getattr(existing, key) != getattr(spec, key):
            raise InputError(f"study {study.study_name!r} exists with another {key} "
                             f"({getattr(existing, key)!r}, not {getattr(spec, key)!r}); "
                             "resume it with the same options, or choose a new --study name")
    return existing


def top_up(study: optuna.Study, storage: BaseStorage, trials: int) -> int:
    """Enqueue trials until ``trials`` are finished, running or waiting; returns how many were added."""
    missing = trials - sum(count(storage, study.study_name, RESERVED).values())
    for _ in range(max(missing, 0)):
        study.enqueue_trial({})
    return max(missing, 0)


def count(storage: BaseStorage, name: str, states=tuple(TrialState)) -> dict[TrialState, int]:
    study_id = storage.get_study_id_from_name(name)
    trials = storage.get_all_trials(study_id, deepcopy=False, states=tuple(states))
    return {state: sum(t.state is state for t in trials) for state in states}


def load(storage: BaseStorage, name: str, **kwargs) -> optuna.Study:
    try:
        return optuna.load_study(study_name=name, storage=storage, **kwargs)
    except KeyError:
        names = study_names(storage)
        raise InputError(f"no study {name!r} in this storage (studies: {', '.join(names) or 'none'}); "
                         "create it first with `imureach tune` or `imureach tune create`") from None


def pop_waiting(storage: BaseStorage, name: str) -> int | None:
    """Take the oldest waiting trial for this process; its id, or None when none is left."""
    study_id = storage.get_study_id_from_name(name)
    for trial in storage.get_all_trials(study_id, deepcopy=False, states=(TrialState.WAITING,)):
        trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, trial.number)
        try:
            if storage.set_trial_state_values(trial_id, TrialState.RUNNING):
                storage.set_trial_system_attr(trial_id, OWNER, {"host": socket.gethostname(), "pid": os.getpid()})
                storage.set_trial_system_attr(trial_id, HEARTBEAT, time.time())  # alive until the heartbeat starts
                return trial_id
        except UpdateFinishedTrialError:  # another process took and finished it meanwhile
            continue
    return None


def recover_stale(study: optuna.Study, storage: BaseStorage, now: float | None = None) -> list[int]:
    """Fail every stale running trial and enqueue it again; returns the failed trials' numbers."""
    spec = spec_of(study)
    now = time.time() if now is None else now
    study_id = storage.get_study_id_from_name(study.study_name)
    failed = []
    for trial in storage.get_all_trials(study_id, deepcopy=False, states=(TrialState.RUNNING,)):
        if not _is_stale(trial, spec.grace_s, now):
            continue
        trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, trial.number)
        try:
            storage.set_trial_state_values(trial_id, TrialState.FAIL)
        except UpdateFinishedTrialError:  # it finished, or another worker failed it first
            continue
        retry(study, trial)
        failed.append(trial.number)
    return failed


def retry(study: optuna.Study, trial: FrozenTrial) -> bool:
    """Enqueue a failed trial's parameters again, unless it has been retried MAX_RETRIES times."""
    retries = int(trial.user_attrs.get("retries", 0))
    if retries >= MAX_RETRIES:
        return False
    attrs = {"retry_of": trial.number, "retries": retries + 1, "default": trial.user_attrs.get("default", False)}
    study.enqueue_trial(trial.params, user_attrs=attrs)
    return True


def _is_stale(trial: FrozenTrial, grace_s: float, now: float) -> bool:
    owner = trial.system_attrs.get(OWNER)
    if owner and owner["host"] == socket.gethostname() and not _alive(int(owner["pid"])):
        return True
    if HEARTBEAT in trial.system_attrs:
        return now - float(trial.system_attrs[HEARTBEAT]) > grace_s
    # No heartbeat at all: its worker died between taking it and the first write. Optuna's start time
    # is the worker's naive local time, off by up to ZONE_SPREAD_S when read in another time zone.
    started = trial.datetime_start.timestamp() if trial.datetime_start else now
    return now - started > grace_s + ZONE_SPREAD_S


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True
