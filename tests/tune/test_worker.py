"""A worker's trial taken over by another worker, and its heartbeat through storage errors."""

from __future__ import annotations

import time

import optuna
from optuna.exceptions import StorageInternalError
from optuna.trial import TrialState

from imureach.models.checkpoint import DivergedError
from imureach.tune import worker as worker_module
from imureach.tune.objective import TrialSetup
from imureach.tune.queue import create_or_resume
from imureach.tune.storage import open_storage
from imureach.tune.worker import Heartbeat, run_worker
from tests.tune.studies import tiny_spec


def test_a_trial_taken_over_as_stale_does_not_stop_its_worker(small_dataset_dir, written_dataset, tmp_path,
                                                              monkeypatch, capsys):
    spec = tiny_spec(small_dataset_dir, written_dataset, trials=2)
    storage = open_storage(str(tmp_path / "study.journal"))
    create_or_resume(storage, "w", spec)
    taken = []

    def run_trial(trial: optuna.Trial, _setup) -> float:
        if not taken:  # another worker fails this trial as stale while it trains
            taken.append(trial.number)
            storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)
            trial.report(1.0, 1)  # raises: the trial is finished
        return 2.0

    monkeypatch.setattr(worker_module, "run_trial", run_trial)
    assert run_worker(storage, "w", TrialSetup(spec, written_dataset, None, tmp_path)) == 2
    assert capsys.readouterr().out == (f"trial {taken[0]} was taken over as stale by another worker; "
                                       "going on with the next\n")
    states = [t.state for t in optuna.load_study(study_name="w", storage=storage).get_trials()]
    assert states == [TrialState.FAIL, TrialState.COMPLETE]


def test_a_trial_that_diverges_fails_alone_and_its_worker_goes_on(small_dataset_dir, written_dataset, tmp_path,
                                                                  monkeypatch, capsys):
    spec = tiny_spec(small_dataset_dir, written_dataset, trials=2)
    storage = open_storage(str(tmp_path / "study.journal"))
    create_or_resume(storage, "w", spec)

    def run_trial(trial: optuna.Trial, _setup) -> float:
        if trial.number == 0:  # as save_checkpoint refuses a model whose training diverged
            raise DivergedError("trials/w/0: not written, the wrist model's weights hold NaN or infinite values")
        return 2.0

    monkeypatch.setattr(worker_module, "run_trial", run_trial)
    assert run_worker(storage, "w", TrialSetup(spec, written_dataset, None, tmp_path)) == 2
    assert capsys.readouterr().out == ("trial 0 failed: trials/w/0: not written, the wrist model's weights hold NaN "
                                       "or infinite values; going on with the next\n")
    states = [t.state for t in optuna.load_study(study_name="w", storage=storage).get_trials()]
    assert states == [TrialState.FAIL, TrialState.COMPLETE]  # failed once, not enqueued again


class _FlakyStorage:
    """Records heartbeats; the 2nd and 3rd writes fail as a database's dropped connection does."""

    def __init__(self) -> None:
        self.beats: list[float] = []
        self.calls = 0

    def set_trial_system_attr(self, trial_id: int, key: str, value: float) -> None:
        self.calls += 1
        if self.calls in (2, 3):
            raise StorageInternalError("connection lost")
        self.beats.append(value)


def test_the_heartbeat_beats_on_after_a_storage_error(capsys):
    storage = _FlakyStorage()
    with Heartbeat(storage, 7, interval_s=0.01):
        deadline = time.monotonic() + 10
        while len(storage.beats) < 4 and time.monotonic() < deadline:
            time.sleep(0.01)
    assert len(storage.beats) >= 4 and storage.calls >= 6  # the thread outlived both errors
    assert capsys.readouterr().out == ("trial 7: heartbeat not written (StorageInternalError: connection lost); "
                                       "retrying every 0.01 s\n")  # once
