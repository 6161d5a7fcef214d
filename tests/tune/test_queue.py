"""When a running trial counts as stale: its heartbeat, from the moment a worker takes it."""

from __future__ import annotations

import time

from optuna.trial import TrialState

from imureach.tune.queue import HEARTBEAT, ZONE_SPREAD_S, create_or_resume, pop_waiting, recover_stale
from imureach.tune.storage import open_storage
from tests.tune.studies import tiny_spec


def _study(small_dataset_dir, written_dataset, tmp_path):
    storage = open_storage(str(tmp_path / "study.journal"))
    study, _ = create_or_resume(storage, "w", tiny_spec(small_dataset_dir, written_dataset, 2))
    return study, storage


def test_a_taken_trial_has_a_heartbeat_before_its_training_starts(small_dataset_dir, written_dataset, tmp_path):
    study, storage = _study(small_dataset_dir, written_dataset, tmp_path)
    before = time.time()
    trial_id = pop_waiting(storage, "w")
    assert before <= storage.get_trial(trial_id).system_attrs[HEARTBEAT] <= time.time()
    beat = storage.get_trial(trial_id).system_attrs[HEARTBEAT]
    assert recover_stale(study, storage, now=beat + 59) == []  # within grace_s (60 s)
    assert recover_stale(study, storage, now=beat + 61) == [storage.get_trial(trial_id).number]


def test_a_trial_without_a_heartbeat_is_not_failed_for_another_time_zone(small_dataset_dir, written_dataset,
                                                                          tmp_path):
    study, storage = _study(small_dataset_dir, written_dataset, tmp_path)
    trial_id = storage.get_trial_id_from_study_id_trial_number(storage.get_study_id_from_name("w"), 0)
    storage.set_trial_state_values(trial_id, TrialState.RUNNING)  # taken; its worker died before any write
    started = storage.get_trial(trial_id).datetime_start.timestamp()
    # read on a machine whose local time is 10 h ahead, the naive start time looks 10 h old
    assert recover_stale(study, storage, now=started + 10 * 3600) == []
    assert recover_stale(study, storage, now=started + ZONE_SPREAD_S + 61) == [0]
