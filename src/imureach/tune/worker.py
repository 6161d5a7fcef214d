"""Workers: take waiting trials from a study until none is left, on this machine or any other.

Every trial gets its own sampler seed, derived from the study's seed and the trial's number
(unique in the study), so a study's draws do not depend on which worker ran which trial, and
workers on different machines never repeat each other's random start.
"""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

import numpy as np
import optuna
from optuna.exceptions import UpdateFinishedTrialError
from optuna.storages import BaseStorage
from optuna.trial import TrialState

from imureach.data.dataset import read_dataset
from imureach.errors import InputError
from imureach.models.checkpoint import DivergedError, check_compatible, load_checkpoint
from imureach.tune.objective import TrialSetup, run_trial
from imureach.tune.queue import HEARTBEAT, count, load, pop_waiting, recover_stale, retry
from imureach.tune.spec import TuneSpec

POLL_S = 1.0  # how often an idle worker looks for retried trials while others still run


def sampler_for(spec: TuneSpec, trial_number: int) -> optuna.samplers.TPESampler:
    seed = int(np.random.SeedSequence([spec.seed, trial_number]).generate_state(1)[0])
    startup = min(10, max(3, spec.trials // 3))  # random draws before TPE models the results
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=startup)


def pruner_for(spec: TuneSpec) -> optuna.pruners.MedianPruner:
    # no pruning within a trial's first curriculum stage: every trial gets that stage's budget
    warmup = spec.train_config().curriculum.max_epochs_per_stage
    return optuna.pruners.MedianPruner(n_startup_trials=4, n_warmup_steps=warmup)


def load_setup(spec: TuneSpec, out: Path, data: Path | None = None, wrist: Path | None = None) -> TrialSetup:
    """The study's dataset (and wrist model) on this machine, checked against the study's hashes."""
    folder = Path(data or spec.data)
    if not folder.exists():
        raise FileNotFoundError(f"{folder}: the study's dataset is not on this machine; copy it here and pass "
                                f"--data DIR (content hash {spec.data_hash})")
    dataset = read_dataset(folder)
    if dataset.meta.content_hash != spec.data_hash:
        raise InputError(f"{folder}: content hash {dataset.meta.content_hash} differs from the study's dataset "
                         f"({spec.data_hash}); pass the same dataset with --data DIR")
    checkpoint = None
    if spec.wrist:
        checkpoint = load_checkpoint(wrist or spec.wrist)
        if checkpoint.weights_hash != spec.wrist_hash:
            raise InputError(f"{wrist or spec.wrist}: not the study's wrist model (weights {spec.wrist_hash}); "
                             "pass the same one with --wrist CKPT")
        check_compatible(checkpoint, dataset.meta)
    return TrialSetup(spec, dataset, checkpoint, Path(out))


class Heartbeat:
    """While a trial runs, a thread writes the time into it every ``interval_s``."""

    def __init__(self, storage: BaseStorage, trial_id: int, interval_s: float) -> None:
        self.storage, self.trial_id, self.interval_s = storage, trial_id, interval_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, daemon=True)

    def __enter__(self) -> "Heartbeat":
        self.storage.set_trial_system_attr(self.trial_id, HEARTBEAT, time.time())
        self._thread.start()
        return self

    def __exit__(self, *_exc) -> None:
        self._stop.set()
        self._thread.join()

    def _beat(self) -> None:
        warned = False
        while not self._stop.wait(self.interval_s):
            try:
                self.storage.set_trial_system_attr(self.trial_id, HEARTBEAT, time.time())
            except UpdateFinishedTrialError:  # failed as stale by another worker: nothing to keep alive
                return
            # Any other error: each storage raises its own (a database's StorageInternalError, a journal
            # file's OSError) and a dropped connection may come back, so beat on while training goes on
            except Exception as error:
                if not warned:
                    print(f"trial {self.trial_id}: heartbeat not written ({type(error).__name__}: {error}); "
                          f"retrying every {self.interval_s:g} s")
                    warned = True


def run_worker(storage: BaseStorage, name: str, setup: TrialSetup, poll_s: float = POLL_S) -> int:
    """Run waiting trials until the study has none waiting or running; returns how many this worker ran."""
    study = load(storage, name)
    ran = 0
    while True:
        recover_stale(study, storage)
        trial_id = pop_waiting(storage, name)
        if trial_id is None:
            if not count(storage, name, (TrialState.RUNNING,))[TrialState.RUNNING]:
                return ran
            time.sleep(poll_s)  # another worker's trial may still fail and come back
            continue
        _run_one(storage, name, setup, trial_id)
        ran += 1


def _run_one(storage: BaseStorage, name: str, setup: TrialSetup, trial_id: int) -> None:
    number = storage.get_trial_number_from_id(trial_id)
    study = load(storage, name, sampler=sampler_for(setup.spec, number), pruner=pruner_for(setup.spec))
    # Optuna wraps a database storage in a cache that must have seen the popped trial before the
    # trial can be written through the study: reading the study's trials shows it. Optuna has no
    # public way to run a trial taken from the queue by id, so optuna.Trial(study, trial_id) is built
    # directly. Both checked against Optuna 5.1.0; pyproject.toml allows >=4.2,<6, and tests/tune run
    # studies this way on a journal file and on PostgreSQL.
    study.get_trials(deepcopy=False)
    with Heartbeat(storage, trial_id, setup.spec.heartbeat_s):
        trial = optuna.Trial(study, trial_id)
        try:
            value = run_trial(trial, setup)
        except optuna.TrialPruned:
            study.tell(trial, state=TrialState.PRUNED, skip_if_finished=True)
        except UpdateFinishedTrialError:  # another worker failed it as stale and enqueued it again
            print(f"trial {number} was taken over as stale by another worker; going on with the next")
        except DivergedError as error:  # these parameters diverge: a failed trial, not a failed worker
            _fail(study, storage, trial_id, requeue=False)
            print(f"trial {number} failed: {error}; going on with the next")
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM: give the trial back, to be run again
            _ignore_signals()  # a second Ctrl-C or SIGTERM must not cut the hand-back short
            _fail(study, storage, trial_id, requeue=True)
            raise
        except Exception:
            _fail(study, storage, trial_id, requeue=False)  # a trial that raises would raise again
            raise
        else:
            study.tell(trial, value, skip_if_finished=True)


def _ignore_signals() -> None:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _fail(study: optuna.Study, storage: BaseStorage, trial_id: int, requeue: bool) -> None:
    try:
        storage.set_trial_state_values(trial_id, TrialState.FAIL)
    except UpdateFinishedTrialError:  # another worker failed it as stale and enqueued it again
        return
    if requeue:
        retry(study, storage.get_trial(trial_id))


def interrupt(_signum, _frame) -> None:
    """A SIGTERM handler: stop as on Ctrl-C, handing the running trial back."""
    raise KeyboardInterrupt
