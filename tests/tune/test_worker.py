"""A worker's trial taken over by another worker, and its heartbeat through storage errors."""

from __future__ import annotations

import optuna
from optuna.trial import TrialState

from imureach.tune import worker as worker_module
from imureach.tune.objective import TrialSetup
from imureach.tune.queue import create_or_resume
from imureach.tune.storage import open_storage
from imureach.tune.worker import run_worker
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
    assert capsys.readouterr().out == f"trial {taken[0]} was taken over as stale by another worker; going on with the next\n"
    states = [t.state for t in optuna.load_study(study_name="w", storage=storage).get_trials()]
    assert states == [TrialState.FAIL, TrialState.COMPLETE]
