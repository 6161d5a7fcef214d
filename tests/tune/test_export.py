"""`imureach tune export` replaces best/ only with a checkpoint of the study's kind."""

from __future__ import annotations

import shutil

import optuna
import pytest

from imureach.errors import InputError
from imureach.tune import worker as worker_module
from imureach.tune.export import export_best
from imureach.tune.objective import TrialSetup
from imureach.tune.queue import create_or_resume
from imureach.tune.storage import open_storage
from imureach.tune.worker import run_worker
from tests.tune.studies import tiny_spec


def test_best_holding_another_kind_of_checkpoint_is_refused(small_dataset_dir, written_dataset, saved_target_dir,
                                                           tmp_path, monkeypatch):
    spec = tiny_spec(small_dataset_dir, written_dataset, trials=1)  # a wrist study
    storage = open_storage(str(tmp_path / "study.journal"))
    create_or_resume(storage, "w", spec)
    monkeypatch.setattr(worker_module, "run_trial", lambda _trial, _setup: 1.0)
    setup = TrialSetup(spec, written_dataset, None, tmp_path)
    assert run_worker(storage, "w", setup) == 1
    shutil.copytree(saved_target_dir, tmp_path / "best")  # another study's export
    before = (tmp_path / "best" / "checkpoint.json").read_bytes()
    with pytest.raises(InputError, match=f"{tmp_path / 'best'}: holds a target checkpoint \\(checkpoint.json\\), "
                                         "which tune export would replace with a wrist checkpoint; choose another "
                                         "--out"):
        export_best(optuna.load_study(study_name="w", storage=storage), setup, tmp_path)
    assert (tmp_path / "best" / "checkpoint.json").read_bytes() == before
