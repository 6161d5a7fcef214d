"""The shared training loop, driven by a scripted model and task: events, learning rate, best weights."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator

import numpy as np
import pytest
import torch
from torch import nn

from imureach.train.curriculum import CurriculumConfig
from imureach.train.loop import TrainConfig, fit


class ScriptedModel(nn.Module):
    """Reports a scripted training error per epoch (one batch an epoch); its weight moves every step."""

    def __init__(self, train_errors: list[float]) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.zeros(1))
        self.train_errors = list(train_errors)
        self.calls = 0

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        error = self.train_errors[min(self.calls, len(self.train_errors) - 1)]
        self.calls += 1
        return self.weight.sum(), {"error_mm": error}


class ScriptedTask:
    def __init__(self, n_steps: int, val_errors: list[float]) -> None:
        self.n_steps = n_steps
        self.val_errors = list(val_errors)
        self.admitted_seen: list[int] = []
        self.weights_seen: list[float] = []

    def batches(self, admitted: int, batch_size: int, rng: np.random.Generator) -> Iterator[dict[str, torch.Tensor]]:
        self.admitted_seen.append(admitted)
        yield {"x": torch.zeros(admitted)}

    def validation_error_mm(self, model: ScriptedModel) -> float:
        self.weights_seen.append(float(model.weight.detach()))
        return self.val_errors[min(len(self.weights_seen) - 1, len(self.val_errors) - 1)]

    def baseline_error_mm(self, admitted: int) -> float:
        return 10.0 * admitted  # what predicting the mean would give: grows as steps are admitted


def config(epochs: int, **curriculum) -> TrainConfig:
    return TrainConfig(epochs=epochs, learning_rate=0.01, lr_factor=0.5, lr_patience=0,
                       curriculum=CurriculumConfig(**{"block": 10, "threshold_mm": 50.0, **curriculum}))


def test_events_learning_rate_resets_and_plateau() -> None:
    train = [80, 80, 40, 80, 80, 40, 80]
    model, task = ScriptedModel(train), ScriptedTask(25, [100.0] * 7)
    result = fit(model, task, config(7, max_epochs_per_stage=5), progress=False)
    assert task.admitted_seen == [10, 10, 10, 20, 20, 20, 25]
    assert [h["admitted"] for h in result.history] == task.admitted_seen  # admitted while training that epoch
    assert [h["epoch"] for h in result.history] == list(range(1, 8))
    assert [h["n_steps"] for h in result.history] == [25] * 7
    assert [h["train_mm"] for h in result.history] == train
    assert [h["event"] for h in result.history] == ["stay", "stay", "advance", "stay", "stay", "completed", "stay"]
    # a failing epoch without improvement halves the rate (patience 0); ADVANCE and COMPLETED reset it
    assert [h["lr"] for h in result.history] == pytest.approx([0.01, 0.005, 0.01, 0.01, 0.005, 0.01, 0.01])
    assert result.status == "complete"
    assert result.fraction_reached == 1.0


def test_ends_on_the_best_validation_weights_seen_once_complete() -> None:
    curriculum_off = TrainConfig(epochs=5, learning_rate=0.01, curriculum=CurriculumConfig(enabled=False))
    task = ScriptedTask(25, [90.0, 70.0, 80.0, 75.0, 95.0])
    model = ScriptedModel([10.0])
    result = fit(model, task, curriculum_off, progress=False)
    assert len(set(task.weights_seen)) == 5  # the weight moved every epoch
    assert float(model.weight.detach()) == task.weights_seen[1]
    assert result.best_val_mm == 70.0
    assert result.status == "complete"


def test_disqualified_run_stops_early() -> None:
    model, task = ScriptedModel([90.0]), ScriptedTask(25, [100.0])
    result = fit(model, task, config(20, max_epochs_per_stage=3), progress=False)
    assert len(result.history) == 3
    assert result.history[-1]["event"] == "disqualified"
    assert result.status == "disqualified"
    assert result.fraction_reached == pytest.approx(10 / 25)
    assert result.best_val_mm == 100.0  # never complete: the last epoch's validation error stands


def test_budget_running_out_before_completion_is_incomplete() -> None:
    task = ScriptedTask(25, [120.0, 110.0])
    result = fit(ScriptedModel([90.0]), task, config(2, max_epochs_per_stage=5), progress=False)
    assert result.status == "incomplete"
    assert result.best_val_mm == 110.0
    assert result.fraction_reached == pytest.approx(10 / 25)


def test_resuming_a_finished_run_trains_nothing(tmp_path) -> None:
    curriculum_off = TrainConfig(epochs=3, learning_rate=0.01, curriculum=CurriculumConfig(enabled=False))
    first_task = ScriptedTask(25, [90.0, 70.0, 80.0])
    first = fit(ScriptedModel([10.0]), first_task, curriculum_off, state_dir=tmp_path / "state", progress=False)
    task, model = ScriptedTask(25, [1.0]), ScriptedModel([10.0])
    again = fit(model, task, curriculum_off, state_dir=tmp_path / "state", progress=False)
    assert task.admitted_seen == []
    assert again.history == first.history
    assert again.best_val_mm == 70.0
    assert float(model.weight.detach()) == first_task.weights_seen[1]  # the stored best weights


def test_resuming_a_disqualified_run_trains_nothing(tmp_path) -> None:
    cfg = config(20, max_epochs_per_stage=3)
    first = fit(ScriptedModel([90.0]), ScriptedTask(25, [100.0]), cfg, state_dir=tmp_path / "state", progress=False)
    task = ScriptedTask(25, [100.0])
    again = fit(ScriptedModel([90.0]), task, cfg, state_dir=tmp_path / "state", progress=False)
    assert again.status == "disqualified"
    assert task.admitted_seen == []
    assert again.history == first.history


def test_the_epoch_hook_sees_every_epoch_with_the_result_so_far() -> None:
    seen = []

    def hook(epoch, result) -> bool:
        seen.append((epoch, result.history[-1]["epoch"], len(result.history), result.status, result.best_val_mm))
        return False

    task = ScriptedTask(25, [120.0, 110.0, 100.0])
    final = fit(ScriptedModel([40.0]), task, config(3, max_epochs_per_stage=5), progress=False, on_epoch_end=hook)
    # admits 10, then 20; all 25 after the second epoch: complete, its error is the best since
    assert seen == [(1, 1, 1, "incomplete", 120.0), (2, 2, 2, "complete", 110.0), (3, 3, 3, "complete", 100.0)]
    assert (final.status, final.best_val_mm, len(final.history)) == ("complete", 100.0, 3)


def test_the_epoch_hook_stops_training_as_a_shorter_run_would_end() -> None:
    curriculum_off = TrainConfig(epochs=5, learning_rate=0.01, curriculum=CurriculumConfig(enabled=False))
    errors = [90.0, 70.0, 80.0, 75.0, 60.0]
    stopped_task, model = ScriptedTask(25, errors), ScriptedModel([10.0])
    stopped = fit(model, stopped_task, curriculum_off, progress=False, on_epoch_end=lambda epoch, _: epoch == 3)
    short_task, short_model = ScriptedTask(25, errors), ScriptedModel([10.0])
    short = fit(short_model, short_task, dataclasses.replace(curriculum_off, epochs=3), progress=False)
    assert len(stopped_task.weights_seen) == 3  # no epoch after the hook said stop
    assert stopped.history == short.history and stopped.best_val_mm == short.best_val_mm == 70.0
    assert float(model.weight.detach()) == float(short_model.weight.detach()) == stopped_task.weights_seen[1]


def test_the_epoch_hook_sees_the_disqualifying_epoch_last() -> None:
    epochs = []

    def hook(epoch, result) -> bool:
        epochs.append((epoch, result.status))
        return False

    fit(ScriptedModel([90.0]), ScriptedTask(25, [100.0]), config(20, max_epochs_per_stage=3), progress=False,
        on_epoch_end=hook)
    assert epochs == [(1, "incomplete"), (2, "incomplete"), (3, "disqualified")]  # then the run ends


@pytest.mark.hostile("bad training option")
@pytest.mark.parametrize(("changes", "message"), [
    ({"epochs": 0}, "training: epochs (--epochs) is 0; expected a whole number from 1 to 100000"),
    ({"epochs": 10**9}, "training: epochs (--epochs) is 1000000000; expected a whole number from 1 to 100000"),
    ({"batch_size": 0}, "training: batch_size (--batch-size) is 0; expected a whole number from 1 to 1048576"),
    ({"learning_rate": 0.0}, "training: learning_rate (--lr) is 0.0; expected a finite rate > 0, e.g. 0.001"),
    ({"learning_rate": math.inf}, "training: learning_rate (--lr) is inf; expected a finite rate > 0, e.g. 0.001"),
    ({"learning_rate": math.nan}, "training: learning_rate (--lr) is nan; expected a finite rate > 0, e.g. 0.001"),
    ({"weight_decay": math.nan}, "training: weight_decay is nan; expected a finite number >= 0, e.g. 1e-5"),
    ({"grad_clip": math.inf}, "training: grad_clip is inf; expected a finite gradient norm > 0, e.g. 1"),
    ({"lr_factor": 1.0}, "training: lr_factor is 1.0; expected a factor between 0 and 1, e.g. 0.8"),
    ({"val_sessions": 0}, "training: val_sessions is 0; expected a whole number from 1 to 100000"),
    ({"patience": -1}, "training: patience (--patience) is -1; expected a whole number from 0 to 100000"),
])
def test_train_config_validation(changes, message: str) -> None:
    with pytest.raises(ValueError) as error:
        TrainConfig(**changes)
    assert str(error.value) == message


def test_target_train_config_validation() -> None:
    from imureach.train.target import TargetTrainConfig

    with pytest.raises(ValueError, match="training: window_stride is 0; expected a whole number from 1 to 100000"):
        TargetTrainConfig(window_stride=0)
    with pytest.raises(ValueError, match=r"training: learning_rate \(--lr\) is inf"):
        TargetTrainConfig(learning_rate=math.inf)


# --- epoch selection: both rules tracked in one run ----------------------------------------------

# constant 40 mm training error: the curriculum (25 steps, blocks of 10, 50 mm) advances after
# epoch 1 and completes after epoch 2; the best validation error over every epoch is epoch 1's,
# the best once complete is epoch 4's
SELECTION_VAL = [60.0, 90.0, 80.0, 70.0, 85.0, 75.0]


def selection_config(selection: str) -> TrainConfig:
    return dataclasses.replace(config(6, max_epochs_per_stage=5), selection=selection)


@pytest.mark.parametrize(("selection", "kept_epoch"), [("after_curriculum", 4), ("every_epoch", 1)])
def test_one_run_tracks_both_selections_and_ends_on_the_configured_one(selection: str, kept_epoch: int) -> None:
    task, model = ScriptedTask(25, SELECTION_VAL), ScriptedModel([40.0])
    result = fit(model, task, selection_config(selection), progress=False)
    assert [h["event"] for h in result.history][:2] == ["advance", "completed"]
    assert result.selection_summary() == {"after_curriculum": {"epoch": 4, "val_mm": 70.0},
                                          "every_epoch": {"epoch": 1, "val_mm": 60.0}}
    assert result.selection == selection
    assert result.best_val_mm == SELECTION_VAL[kept_epoch - 1]
    assert float(model.weight.detach()) == task.weights_seen[kept_epoch - 1]
    # the other rule's weights come with the result: no second training run needed
    assert float(result.weights("every_epoch")["weight"]) == task.weights_seen[0]
    assert float(result.weights("after_curriculum")["weight"]) == task.weights_seen[3]


def test_a_run_that_never_completes_keeps_no_after_curriculum_epoch() -> None:
    task, model = ScriptedTask(25, [120.0, 110.0, 115.0]), ScriptedModel([90.0])
    result = fit(model, task, config(3, max_epochs_per_stage=5), progress=False)
    assert result.status == "incomplete"
    assert result.selection_summary() == {"after_curriculum": {"epoch": None, "val_mm": None},
                                          "every_epoch": {"epoch": 2, "val_mm": 110.0}}
    assert result.best_val_mm == 115.0  # the paper's rule kept nothing: the last epoch's error stands
    assert float(model.weight.detach()) == task.weights_seen[-1]  # and its weights
    assert float(result.weights("after_curriculum")["weight"]) == task.weights_seen[-1]
    assert float(result.weights("every_epoch")["weight"]) == task.weights_seen[1]


@pytest.mark.parametrize("selection", ["after_curriculum", "every_epoch"])
def test_a_resumed_run_selects_as_an_uninterrupted_one(tmp_path, selection: str) -> None:
    cfg = selection_config(selection)
    whole_task, whole_model = ScriptedTask(25, SELECTION_VAL), ScriptedModel([40.0])
    whole = fit(whole_model, whole_task, cfg, progress=False)
    state = tmp_path / "state"
    fit(ScriptedModel([40.0]), ScriptedTask(25, SELECTION_VAL), cfg, state_dir=state, progress=False,
        on_epoch_end=lambda epoch, _: epoch == 3)  # interrupted after epoch 3
    task, model = ScriptedTask(25, SELECTION_VAL[3:]), ScriptedModel([40.0])
    resumed = fit(model, task, cfg, state_dir=state, progress=False)
    assert len(task.weights_seen) == 3  # epochs 4-6 only
    assert resumed.history == whole.history
    assert resumed.selection_summary() == whole.selection_summary()
    assert float(model.weight.detach()) == float(whole_model.weight.detach())
    for rule in ("after_curriculum", "every_epoch"):
        assert torch.equal(resumed.weights(rule)["weight"], whole.weights(rule)["weight"])


def test_selection_is_validated() -> None:
    from imureach.errors import InputError

    with pytest.raises(InputError, match="training: selection is 'best'; expected one of after_curriculum, "
                                         "every_epoch"):
        TrainConfig(selection="best")


# --- early stopping ----------------------------------------------------------------------------

@pytest.mark.parametrize(("selection", "trained"), [("every_epoch", 4), ("after_curriculum", 6)])
def test_patience_stops_the_run_where_its_rule_stopped_improving(selection: str, trained: int) -> None:
    """SELECTION_VAL with patience 2, the curriculum complete at epoch 2: every_epoch keeps epoch 1
    and stops 2 epochs after the completion; the paper's rule keeps epoch 4, then 5 and 6 are worse."""
    cfg = dataclasses.replace(selection_config(selection), epochs=8, patience=2)
    whole_task, whole_model = ScriptedTask(25, SELECTION_VAL + [99.0, 99.0]), ScriptedModel([40.0])
    whole = fit(whole_model, whole_task, dataclasses.replace(cfg, patience=0), progress=False)
    task, model = ScriptedTask(25, SELECTION_VAL + [99.0, 99.0]), ScriptedModel([40.0])
    stopped = fit(model, task, cfg, progress=False)
    assert len(task.weights_seen) == len(stopped.history) == trained
    assert stopped.history == whole.history[:trained]  # the same epochs as the run of every epoch
    assert stopped.selection_summary()[selection] == whole.selection_summary()[selection]
    assert float(model.weight.detach()) == float(whole_model.weight.detach())  # and the same weights kept


def test_patience_is_reset_by_every_better_epoch() -> None:
    curriculum_off = TrainConfig(epochs=10, learning_rate=0.01, patience=2, curriculum=CurriculumConfig(enabled=False))
    task = ScriptedTask(25, [90.0, 95.0, 80.0, 85.0, 70.0, 75.0, 76.0, 10.0])
    result = fit(ScriptedModel([10.0]), task, curriculum_off, progress=False)
    assert [h["epoch"] for h in result.history] == [1, 2, 3, 4, 5, 6, 7]  # 8 would have been better: never seen
    assert result.best_val_mm == 70.0


def test_a_resumed_run_whose_patience_is_spent_trains_nothing(tmp_path) -> None:
    curriculum_off = TrainConfig(epochs=10, learning_rate=0.01, patience=2, curriculum=CurriculumConfig(enabled=False))
    fit(ScriptedModel([10.0]), ScriptedTask(25, [70.0, 80.0, 90.0]), curriculum_off, state_dir=tmp_path / "state",
        progress=False)
    task = ScriptedTask(25, [1.0])
    again = fit(ScriptedModel([10.0]), task, curriculum_off, state_dir=tmp_path / "state", progress=False)
    assert task.admitted_seen == []
    assert len(again.history) == 3 and again.best_val_mm == 70.0


def test_patience_never_stops_a_run_inside_its_curriculum() -> None:
    """Stage epochs without a better validation error (the learning rate reset by each advance) do not
    end the run: it would be reported incomplete."""
    cfg = dataclasses.replace(config(10, block=10, max_epochs_per_stage=5), selection="every_epoch", patience=1)
    train = [80.0, 80.0, 40.0, 80.0, 40.0, 40.0]  # advance at epoch 3, complete at epoch 5 (25 steps)
    task = ScriptedTask(25, [50.0, 60.0, 70.0, 80.0, 90.0, 95.0, 10.0])
    result = fit(ScriptedModel(train), task, cfg, progress=False)
    assert result.status == "complete"
    assert [h["event"] for h in result.history] == ["stay", "stay", "advance", "stay", "completed", "stay"]
    assert result.best_val_mm == 50.0  # epoch 1 kept; one epoch past the completion, then stopped
