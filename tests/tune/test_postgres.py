"""Scale-out against a real PostgreSQL server: two worker processes at once on one study.

.ci/run starts a throwaway server on 127.0.0.1 and sets IMUREACH_TEST_POSTGRES_URL; without it
(a developer machine with no server) the test is skipped.
"""

from __future__ import annotations

import os
import uuid

import optuna
import pytest
from optuna.trial import TrialState

from imureach.tune.queue import OWNER, create_or_resume
from imureach.tune.run import run_local_workers
from imureach.tune.storage import open_storage
from tests.tune.studies import tiny_spec

URL = os.environ.get("IMUREACH_TEST_POSTGRES_URL", "")

pytestmark = pytest.mark.skipif(not URL, reason="IMUREACH_TEST_POSTGRES_URL is not set (.ci/run starts a "
                                                "PostgreSQL server and sets it)")


def test_two_workers_share_one_study_exactly(small_dataset_dir, written_dataset, tmp_path):
    name = f"wrist-{uuid.uuid4().hex[:8]}"  # a server may keep studies of earlier runs
    trials = 6
    storage = open_storage(URL)
    create_or_resume(storage, name, tiny_spec(small_dataset_dir, written_dataset, trials, epochs=4))
    run_local_workers(URL, name, tmp_path, workers=2, trials=trials, progress=False)
    study = optuna.load_study(study_name=name, storage=open_storage(URL))
    done = study.get_trials()
    assert sorted(t.number for t in done) == list(range(trials))  # none lost, none duplicated, none extra
    assert all(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in done)
    owners = {t.system_attrs[OWNER]["pid"] for t in done}
    assert len(owners) == 2  # both workers ran trials
    runs = sorted((t.datetime_start, t.datetime_complete) for t in done)
    assert any(later[0] < earlier[1] for earlier, later in zip(runs, runs[1:]))  # at the same time
