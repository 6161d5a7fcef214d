"""The curriculum-aware objective: ordering of scores, and one trial trained for real."""

from __future__ import annotations

import math

import optuna
import pytest

from imureach.models.checkpoint import load_checkpoint
from imureach.train.curriculum import CurriculumConfig
from imureach.tune import models as tune_models
from imureach.tune.models import tunable
from imureach.tune.objective import STALL_MM, TrialSetup, decode, run_trial, score
from tests.tune.studies import tiny_spec


def test_every_complete_trial_beats_every_stalled_one():
    complete = score("complete", 1.0, 500.0)  # a poor model that completed the curriculum
    stalled = score("disqualified", 0.75, 40.0)  # a better error, but three quarters of the curriculum
    assert complete < stalled
    assert score("incomplete", 0.99, 900.0) < score("disqualified", 0.5, 10.0)  # further in the curriculum first
    assert score("disqualified", 0.5, 60.0) < score("disqualified", 0.5, 70.0)  # then the error
    assert score("complete", 1.0, 60.0) < score("complete", 1.0, 70.0)


def test_diverged_runs_score_worst_in_their_class():
    assert score("complete", 1.0, math.nan) == STALL_MM
    assert score("complete", 1.0, math.inf) > score("complete", 1.0, 1e5)
    assert score("disqualified", 0.25, math.nan) > score("disqualified", 0.25, 1e5)


@pytest.mark.parametrize("status,fraction,error", [("complete", 1.0, 73.25), ("disqualified", 0.25, 151.5),
                                                   ("incomplete", 0.75, 99.0)])
def test_decode_inverts_score(status, fraction, error):
    assert decode(score(status, fraction, error)) == pytest.approx((fraction, error))


def _one_trial(spec, dataset, out, params, pruner=None):
    study = optuna.create_study(study_name="tuned", pruner=pruner)
    study.enqueue_trial(params)
    trial = study.ask()
    value = run_trial(trial, TrialSetup(spec, dataset, None, out))
    study.tell(trial, value)
    return study.trials[0]


def test_a_disqualified_trial_scores_behind_a_complete_one(small_dataset_dir, written_dataset, tmp_path):
    params = dict(tunable("wrist").default, layers=1, width=32)
    direct = tiny_spec(small_dataset_dir, written_dataset, 1, curriculum=CurriculumConfig(enabled=False))
    complete = _one_trial(direct, written_dataset, tmp_path / "a", params)
    assert complete.user_attrs["status"] == "complete"
    impossible = CurriculumConfig(block=30, threshold_mm=0.001, max_epochs_per_stage=2)  # no stage can pass
    spec = tiny_spec(small_dataset_dir, written_dataset, 1, epochs=6, curriculum=impossible)
    stalled = _one_trial(spec, written_dataset, tmp_path / "b", params)
    assert stalled.user_attrs["status"] == "disqualified" and stalled.user_attrs["epochs"] == 2  # stopped early
    assert stalled.user_attrs["fraction_reached"] == 0.25
    assert stalled.value == score("disqualified", 0.25, stalled.user_attrs["val_mm"]) > complete.value
    assert sorted(stalled.intermediate_values) == [1, 2]


def test_the_trial_checkpoint_holds_the_reported_error(small_dataset_dir, written_dataset, tmp_path):
    spec = tiny_spec(small_dataset_dir, written_dataset, 1, epochs=3)
    trial = _one_trial(spec, written_dataset, tmp_path, dict(tunable("wrist").default, layers=2, width=64))
    checkpoint = load_checkpoint(trial.user_attrs["checkpoint"])
    assert checkpoint.weights_hash == trial.user_attrs["weights_hash"]
    assert checkpoint.metrics["val_mm"] == trial.user_attrs["val_mm"]
    assert [h["epoch"] for h in checkpoint.history] == [1, 2, 3]  # resumed epoch by epoch, one history
    assert checkpoint.model.config.hidden_sizes == (64, 64)
    assert trial.value == score(checkpoint.metrics["status"], checkpoint.metrics["fraction_reached"],
                                checkpoint.metrics["val_mm"])
    assert trial.user_attrs["checkpoint"] == str((tmp_path / "trials" / "tuned" / "0").resolve())
    assert not list((tmp_path / "trials").rglob(".*training"))  # the resumable state is cleaned up


class _PruneFrom(optuna.pruners.BasePruner):
    """Prunes every trial once it has reported ``step``."""

    def __init__(self, step: int) -> None:
        self.step = step

    def prune(self, study, trial) -> bool:
        return trial.last_step is not None and trial.last_step >= self.step


def test_a_pruned_trial_stops_in_its_one_training_run(small_dataset_dir, written_dataset, tmp_path, monkeypatch):
    runs = []
    train_wrist = tune_models.train_wrist

    def counted(*args, **kwargs):
        runs.append(1)
        return train_wrist(*args, **kwargs)

    monkeypatch.setattr(tune_models, "train_wrist", counted)
    spec = tiny_spec(small_dataset_dir, written_dataset, 1, epochs=4, curriculum=CurriculumConfig(enabled=False))
    study = optuna.create_study(study_name="tuned", pruner=_PruneFrom(2))
    study.enqueue_trial(dict(tunable("wrist").default, layers=1, width=32))
    trial = study.ask()
    with pytest.raises(optuna.TrialPruned, match=r"^pruned at epoch 2 \(score \d+\.\d\)$"):
        run_trial(trial, TrialSetup(spec, written_dataset, None, tmp_path))
    study.tell(trial, state=optuna.trial.TrialState.PRUNED)
    pruned = study.trials[0]
    assert runs == [1]  # one training run, stopped by the epoch hook: not one run per epoch
    assert sorted(pruned.intermediate_values) == [1, 2] and pruned.user_attrs["epochs"] == 2
    assert pruned.user_attrs["status"] == "complete"  # direct training: complete from the first epoch
    assert pruned.intermediate_values[2] == score("complete", 1.0, pruned.user_attrs["val_mm"])
    assert "checkpoint" not in pruned.user_attrs  # as before: a checkpoint is kept for finished trials only


def test_the_last_epoch_is_never_pruned(small_dataset_dir, written_dataset, tmp_path):
    spec = tiny_spec(small_dataset_dir, written_dataset, 1, epochs=2, curriculum=CurriculumConfig(enabled=False))
    trial = _one_trial(spec, written_dataset, tmp_path, dict(tunable("wrist").default, layers=1, width=32),
                       pruner=_PruneFrom(2))
    assert trial.state is optuna.trial.TrialState.COMPLETE and sorted(trial.intermediate_values) == [1, 2]
    assert trial.value == trial.intermediate_values[2]
