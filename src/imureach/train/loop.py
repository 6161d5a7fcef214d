"""The training loop shared by every model: Adam, plateau schedule, clipping, curriculum, resume.

Epoch selection: one run tracks two rules at once and ends on the weights of the configured one.
``after_curriculum`` (the paper's) keeps the best validation error among the epochs trained once
every time step is admitted; ``every_epoch`` keeps the best over every epoch, the rule direct
training has in effect (its curriculum is complete from the start), so a curriculum run selected
this way is compared with a direct run on equal terms. ``FitResult.weights(rule)`` gives either.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from imureach.atomic import write_folder
from imureach.errors import InputError
from imureach.train.curriculum import CurriculumConfig, Event, ReverseCurriculum, State


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 40
    batch_size: int = 256
    learning_rate: float = 1e-3
    weight_decay: float = 1e-5
    grad_clip: float = 1.0
    lr_factor: float = 0.8  # ReduceLROnPlateau, as in the original runs
    lr_patience: int = 1
    val_sessions: int = 1
    seed: int = 0
    curriculum: CurriculumConfig = field(default_factory=CurriculumConfig)
    selection: str = "after_curriculum"  # which epoch's weights the run keeps (SELECTIONS; the paper's rule)
    # early stopping: end the run once this many epochs after the curriculum completes brought no better
    # validation error than the one ``selection`` keeps; 0 trains every epoch (the paper's runs)
    patience: int = 0

    def without_curriculum(self):
        """The same training, directly on every time step."""
        return dataclasses.replace(self, curriculum=dataclasses.replace(self.curriculum, enabled=False))

    def __post_init__(self) -> None:
        check_count("epochs", self.epochs, 1, MAX_EPOCHS, "--epochs")
        check_count("batch_size", self.batch_size, 1, MAX_BATCH, "--batch-size")
        check_number("learning_rate", self.learning_rate, "a finite rate > 0, e.g. 0.001", lambda v: v > 0, "--lr")
        check_number("weight_decay", self.weight_decay, "a finite number >= 0, e.g. 1e-5", lambda v: v >= 0)
        check_number("grad_clip", self.grad_clip, "a finite gradient norm > 0, e.g. 1", lambda v: v > 0)
        check_number("lr_factor", self.lr_factor, "a factor between 0 and 1, e.g. 0.8", lambda v: 0 < v < 1)
        check_count("lr_patience", self.lr_patience, 0, MAX_EPOCHS)
        check_count("val_sessions", self.val_sessions, 1, MAX_EPOCHS)
        check_count("patience", self.patience, 0, MAX_EPOCHS, "--patience")
        if self.selection not in SELECTIONS:
            raise InputError(f"training: selection is {self.selection!r}; expected one of {', '.join(SELECTIONS)} "
                             "(after_curriculum: the paper's rule; every_epoch: as direct training selects)")


# Epoch selection rules: the best validation error once the curriculum is complete, or over every epoch.
SELECTIONS = ("after_curriculum", "every_epoch")
MAX_EPOCHS = 100_000
MAX_BATCH = 1 << 20


def check_count(name: str, value: int, low: int, high: int, flag: str = "") -> None:
    """A whole number from ``low`` to ``high``, or an InputError naming the field (and its flag)."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise InputError(f"training: {name}{f' ({flag})' if flag else ''} is {value!r}; expected a whole number "
                         f"from {low} to {high}")


def check_number(name: str, value: float, expected: str, within, flag: str = "") -> None:
    """A finite number for which ``within`` holds (NaN and infinity never do: they train a NaN model)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or not within(value):
        raise InputError(f"training: {name}{f' ({flag})' if flag else ''} is {value!r}; expected {expected}")


class Task(Protocol):
    """What the loop trains on: batches from the admitted time steps, and a validation error."""

    n_steps: int

    def batches(
        self, admitted: int, batch_size: int, rng: np.random.Generator
    ) -> Iterator[dict[str, torch.Tensor]]: ...

    def validation_error_mm(self, model: torch.nn.Module) -> float: ...

    def baseline_error_mm(self, admitted: int) -> float:
        """The error (mm) of predicting the mean label of the admitted steps (a scaled threshold's unit)."""
        ...


@dataclass
class Selection:
    """The epoch a selection rule keeps: 1-based ``epoch`` and its validation error (mm); ``epoch``
    None when no epoch qualified (``after_curriculum`` in a run that never completed)."""

    epoch: int | None = None
    val_mm: float = math.inf
    weights: dict[str, torch.Tensor] | None = field(default=None, repr=False, compare=False)

    def offer(self, epoch: int, val_mm: float, model: torch.nn.Module) -> "Selection":
        """This selection after an epoch that qualifies for it: kept if no better one came before."""
        if val_mm >= self.val_mm:
            return self
        return Selection(epoch, val_mm, {k: v.detach().clone() for k, v in model.state_dict().items()})

    def summary(self) -> dict[str, Any]:
        return {"epoch": self.epoch, "val_mm": self.val_mm if self.epoch is not None else None}


@dataclass
class FitResult:
    history: list[dict[str, Any]]
    status: str  # "complete" | "incomplete" (epochs ran out) | "disqualified"
    fraction_reached: float
    best_val_mm: float  # of the configured selection (the last epoch's when it kept none)
    selection: str = "after_curriculum"
    selections: dict[str, Selection] = field(default_factory=dict)
    final_weights: dict[str, torch.Tensor] | None = field(default=None, repr=False, compare=False)

    def weights(self, rule: str) -> dict[str, torch.Tensor] | None:
        """The weights ``rule`` keeps (the last epoch's when it kept none); None before any epoch."""
        selected = self.selections.get(rule)
        return selected.weights if selected is not None and selected.weights is not None else self.final_weights

    def val_mm(self, rule: str) -> float:
        """The validation error (mm) of the epoch ``rule`` keeps (the last epoch's when it kept none)."""
        selected = self.selections.get(rule)
        if selected is not None and selected.epoch is not None:
            return selected.val_mm
        return self.history[-1]["val_mm"] if self.history else math.inf

    def selection_summary(self) -> dict[str, dict[str, Any]]:
        """Epoch and validation error (mm) of each rule, for a checkpoint's metrics."""
        return {rule: selected.summary() for rule, selected in self.selections.items()}


class EpochHook(Protocol):
    """Called by ``fit`` after every epoch it trains, with the 1-based epoch number and the result
    as it would be if training ended now (``result.history[-1]`` is this epoch's record);
    returning True stops training there (e.g. an Optuna pruner's verdict)."""

    def __call__(self, epoch: int, result: FitResult) -> bool: ...


def fit(
    model: torch.nn.Module,
    task: Task,
    config: TrainConfig,
    state_dir: Path | None = None,
    progress: bool = True,
    label: str = "train",
    on_epoch_end: EpochHook | None = None,
) -> FitResult:
    """Train ``model`` in place, ending on the weights ``config.selection`` keeps (the last epoch's
    when it kept none); resumable from ``state_dir``. The result holds both rules' epochs and weights.

    ``on_epoch_end`` sees each epoch trained in this call (not those restored from ``state_dir``)
    and may stop the run early; a stopped run returns its result so far.
    """
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    plateau = _plateau(optimizer, config)
    curriculum = ReverseCurriculum(config.curriculum, task.n_steps, task.baseline_error_mm)
    history: list[dict[str, Any]] = []
    best = {rule: Selection() for rule in SELECTIONS}
    start = 0
    if state_dir is not None and (state_dir / "state.json").exists():
        start = _load_state(state_dir, model, optimizer, plateau, curriculum, history, best, rng)
        if curriculum.state is State.DISQUALIFIED:
            start = config.epochs  # a disqualified run stays disqualified: nothing more to train
    bar = tqdm(range(start, config.epochs), desc=label, disable=not progress, unit="epoch", initial=start,
               total=config.epochs, leave=False)
    for epoch in bar:
        if _patience_spent(best[config.selection], history, curriculum, config.patience):
            break
        train_mm = _train_epoch(model, task, optimizer, curriculum.admitted, config, rng)
        admitted = curriculum.admitted
        threshold_mm = curriculum.threshold_mm if curriculum.state is State.TRAINING else None  # this epoch's bar
        event = curriculum.step(train_mm)
        val_mm = task.validation_error_mm(model)
        if event in (Event.ADVANCE, Event.COMPLETED):
            _reset_learning_rate(optimizer, config)
            plateau = _plateau(optimizer, config)
        else:
            plateau.step(val_mm if curriculum.state is State.COMPLETE else train_mm)
        best["every_epoch"] = best["every_epoch"].offer(epoch + 1, val_mm, model)
        if curriculum.state is State.COMPLETE:
            best["after_curriculum"] = best["after_curriculum"].offer(epoch + 1, val_mm, model)
        history.append({"epoch": epoch + 1, "admitted": admitted, "n_steps": task.n_steps, "train_mm": train_mm,
                        "threshold_mm": threshold_mm, "val_mm": val_mm, "lr": optimizer.param_groups[0]["lr"],
                        "event": event.value})
        bar.set_postfix(stage=f"{admitted}/{task.n_steps}", train=f"{train_mm:.1f}mm", val=f"{val_mm:.1f}mm")
        if state_dir is not None:
            _save_state(state_dir, epoch + 1, model, optimizer, plateau, curriculum, history, best, rng)
        stop = on_epoch_end is not None and on_epoch_end(epoch + 1, _result(history, curriculum, best, config))
        if stop or curriculum.state is State.DISQUALIFIED:
            break
    bar.close()
    result = _result(history, curriculum, best, config)
    result.final_weights = {k: v.detach().clone() for k, v in model.state_dict().items()}
    if best[config.selection].weights is not None:
        model.load_state_dict(best[config.selection].weights)
    return result


def _patience_spent(kept: Selection, history: list[dict[str, Any]], curriculum: ReverseCurriculum,
                    patience: int) -> bool:
    """Whether early stopping ends the run: ``patience`` epochs with no better one than the kept,
    counted once the curriculum is complete (a stage's epochs never stop a run: it would end
    "incomplete"), from the later of the kept epoch and the curriculum's completion."""
    if patience == 0 or kept.epoch is None or curriculum.state is not State.COMPLETE:
        return False
    completed = next((h["epoch"] for h in history if h["event"] == Event.COMPLETED.value), 0)
    return len(history) - max(kept.epoch, completed) >= patience


def _result(history: list[dict[str, Any]], curriculum: ReverseCurriculum, best: dict[str, Selection],
            config: TrainConfig) -> FitResult:
    """The run so far, its error that of the configured selection."""
    # "incomplete": the epoch budget ran out before every step was admitted
    status = {State.DISQUALIFIED: "disqualified", State.TRAINING: "incomplete"}.get(curriculum.state, "complete")
    result = FitResult(list(history), status, curriculum.fraction_reached, math.inf, config.selection, dict(best))
    result.best_val_mm = result.val_mm(config.selection)
    return result


def _train_epoch(model, task: Task, optimizer, admitted: int, config: TrainConfig, rng) -> float:
    model.train()
    total, count = 0.0, 0
    for batch in task.batches(admitted, config.batch_size, rng):
        loss, info = model(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
        optimizer.step()
        size = len(next(iter(batch.values())))
        total += info["error_mm"] * size
        count += size
    model.eval()
    return total / max(count, 1)


def _plateau(optimizer, config: TrainConfig):
    return torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer, factor=config.lr_factor, patience=config.lr_patience)


def _reset_learning_rate(optimizer, config: TrainConfig) -> None:
    for group in optimizer.param_groups:
        group["lr"] = config.learning_rate


# --- resumable training state: tensors in safetensors, the rest in JSON -------------------------


def _save_state(folder: Path, epoch, model, optimizer, plateau, curriculum, history, best, rng) -> None:
    write_folder(folder, lambda staging: _write_state(staging, epoch, model, optimizer, plateau, curriculum,
                                                     history, best, rng))


def _write_state(staging: Path, epoch, model, optimizer, plateau, curriculum, history, best, rng) -> None:
    tensors = {f"model.{k}": v.contiguous() for k, v in model.state_dict().items()}
    for rule, selected in best.items():
        tensors.update({f"best.{rule}.{k}": v.contiguous() for k, v in (selected.weights or {}).items()})
    optimizer_state = optimizer.state_dict()
    for index, values in optimizer_state["state"].items():
        tensors.update({f"adam.{index}.{k}": torch.as_tensor(v).contiguous() for k, v in values.items()})
    tensors["torch_rng"] = torch.get_rng_state()
    save_file(tensors, staging / "state.safetensors")
    meta = {
        "epoch": epoch,
        "param_groups": optimizer_state["param_groups"],
        "plateau": {k: v for k, v in plateau.state_dict().items() if k != "optimizer"},
        "curriculum": curriculum.state_dict(),
        "history": history,
        "selections": {rule: selected.summary() for rule, selected in best.items()},
        "numpy_rng": rng.bit_generator.state,
    }
    (staging / "state.json").write_text(json.dumps(meta))


def _load_state(folder: Path, model, optimizer, plateau, curriculum, history, best, rng) -> int:
    meta = json.loads((folder / "state.json").read_text())
    tensors = load_file(folder / "state.safetensors")
    model.load_state_dict({k[6:]: v for k, v in tensors.items() if k.startswith("model.")})
    for rule, kept in meta["selections"].items():
        prefix = f"best.{rule}."
        weights = {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}
        best[rule] = Selection(kept["epoch"], kept["val_mm"], weights) if kept["epoch"] is not None else Selection()
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in tensors.items():
        if key.startswith("adam."):
            _, index, name = key.split(".", 2)
            state.setdefault(int(index), {})[name] = value
    optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    plateau.load_state_dict(meta["plateau"])
    curriculum.load_state_dict(meta["curriculum"])
    history.extend(meta["history"])
    rng.bit_generator.state = meta["numpy_rng"]
    torch.set_rng_state(tensors["torch_rng"])
    return int(meta["epoch"])
