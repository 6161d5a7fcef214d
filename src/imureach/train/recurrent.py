"""Training the recurrent target predictor on whole episodes, from each one's first sample.

Every step of an episode is labelled with the episode's final wrist position, so the model learns to
predict from the rest pose before the motion, through the motion, and after the hand has stopped.
The loss weights the steps linearly from ``early_weight`` at the first to 1 at the last: the steps
after the motion ends are easy (the wrist estimate is the target) and fill a third of an episode, so
a mild ramp keeps the steps in the motion, where a robot needs the prediction, the heavier part of
the loss without letting the rest pose before onset, which no model can read the target from, rule it.

No curriculum by default (the command line has none for this model): the reverse curriculum
admits each episode's first steps first, here its first samples as a prefix of the sequence, and
those are the rest pose, whose error is the spread of the targets, so its thresholds are out of
reach. Wrist estimates come from the frozen wrist model, run once on the training sessions, or
(``oof_folds``) out of fold, from wrist models retrained without each one's session (imureach.train.oof).

The same function trains the cell-posterior model (kind "posterior", a PosteriorModelConfig): each
step is also labelled with the reach's cell, its cells' anchors are the training reaches' mean
final wrist per cell, and after training its temperature and deviation scale are fitted on the
held-out sessions (imureach.train.posterior).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from imureach.config import to_dict
from imureach.data.dataset import Dataset
from imureach.errors import InputError
from imureach.features.normalizer import Normalizer
from imureach.features.sets import feature_channels
from imureach.models.checkpoint import Checkpoint, check_compatible
from imureach.models.inference import step_inputs
from imureach.models.posterior import PosteriorModelConfig
from imureach.models.recurrent import RecurrentModelConfig, RecurrentTarget
from imureach.models.registry import model_kind
from imureach.train.curriculum import CurriculumConfig
from imureach.train.data import episode_arrays, split_by_session
from imureach.train.loop import EpochHook, FitResult, TrainConfig, check_number, fit
from imureach.train.posterior import calibrate, cell_anchors, cell_indices
from imureach.train.target import check_folds, wrist_estimates


@dataclass(frozen=True)
class RecurrentTrainConfig(TrainConfig):
    epochs: int = 60
    batch_size: int = 32  # episodes (whole sequences) per batch
    learning_rate: float = 3e-3
    early_weight: float = 2.0  # loss weight of an episode's first step, relative to its last (linear between)
    curriculum: CurriculumConfig = field(default_factory=lambda: CurriculumConfig(enabled=False))
    # wrist estimates to train on: 0, the wrist model's own on its training sessions; K >= 2, out of
    # fold from K wrist models retrained without each fold of sessions (imureach.train.oof)
    oof_folds: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_number("early_weight", self.early_weight, "a finite weight > 0, e.g. 2 (1: every step alike)",
                     lambda v: v > 0)
        check_folds(self.oof_folds)


def step_weights(n_steps: int, early_weight: float) -> torch.Tensor:
    """(n_steps,) loss weights, ``early_weight`` at the first step to 1 at the last, mean 1."""
    weights = torch.linspace(early_weight, 1.0, n_steps, dtype=torch.float32)
    return weights / weights.mean()


class SequenceTask:
    """Whole episodes as sequences; an admitted count (the loop's) keeps each one's first steps."""

    def __init__(self, inputs: np.ndarray, labels: np.ndarray, val_inputs: np.ndarray, val_labels: np.ndarray,
                 early_weight: float, cells: np.ndarray | None = None) -> None:
        self.inputs, self.labels = torch.from_numpy(inputs), torch.from_numpy(labels)
        self.val_inputs, self.val_labels = torch.from_numpy(val_inputs), torch.from_numpy(val_labels)
        self.cells = None if cells is None else torch.from_numpy(cells)  # (E,) each reach's cell index
        self.n_steps = inputs.shape[1]
        self.early_weight = early_weight

    def batches(self, admitted: int, batch_size: int, rng: np.random.Generator) -> Iterator[dict[str, torch.Tensor]]:
        weights = step_weights(self.n_steps, self.early_weight)[:admitted]
        order = torch.from_numpy(rng.permutation(len(self.inputs)))
        for start in range(0, len(order), batch_size):
            chosen = order[start:start + batch_size]
            batch = {"inputs": self.inputs[chosen, :admitted], "target": self.labels[chosen],
                     "weights": weights / weights.mean()}
            yield batch if self.cells is None else {**batch, "cell": self.cells[chosen]}

    @torch.no_grad()
    def validation_error_mm(self, model: RecurrentTarget) -> float:
        """Mean Euclidean error (mm) over every step of every held-out episode, unweighted."""
        errors = [torch.linalg.vector_norm(model.predict_sequence(self.val_inputs[i:i + 256])
                                           - self.val_labels[i:i + 256, None], dim=-1)
                  for i in range(0, len(self.val_inputs), 256)]
        return float(1000.0 * torch.cat(errors).mean())

    def baseline_error_mm(self, admitted: int) -> float:
        """Mean distance (mm) of the labels to their mean: every step of an episode has its label."""
        labels = self.labels.double()
        return float(1000.0 * torch.linalg.vector_norm(labels - labels.mean(dim=0), dim=-1).mean())


def train_recurrent(
    dataset: Dataset,
    wrist: Checkpoint | None,
    model_config: RecurrentModelConfig = RecurrentModelConfig(),
    train_config: RecurrentTrainConfig = RecurrentTrainConfig(),
    state_dir: Path | None = None,
    progress: bool = True,
    on_epoch_end: EpochHook | None = None,
) -> Checkpoint:
    """A recurrent checkpoint (kind "recurrent") trained on the dataset's train split, validated on
    its last sessions; ``wrist`` gives the position inputs (needed unless ``input`` is "raw")."""
    kind = "posterior" if isinstance(model_config, PosteriorModelConfig) else "recurrent"
    if model_config.uses_positions and wrist is None:
        raise InputError(f"{kind} model input {model_config.input!r} needs a wrist model (--wrist CKPT)")
    if wrist is not None:
        check_compatible(wrist, dataset.meta)
    train, val = split_by_session(episode_arrays(dataset, "train"), train_config.val_sessions)
    estimates, inputs_report = wrist_estimates(dataset, wrist, model_config, train_config, train, val, progress)
    inputs = step_inputs(model_config, train.imu, estimates[0])
    val_inputs = step_inputs(model_config, val.imu, estimates[1])
    torch.manual_seed(train_config.seed)  # the seed fixes the initial weights too
    model = model_kind(kind).build(model_config, inputs.shape[-1])
    x_norm, y_norm = Normalizer().fit(inputs), Normalizer().fit(train.final_wrist)
    model.set_normalization(x_norm.mean_, x_norm.scale_, y_norm.mean_, y_norm.scale_)
    cells = None
    if kind == "posterior":
        board = dataset.meta.board
        cells = cell_indices(board, model_config, train.target_cell)
        model.anchors.copy_(torch.from_numpy(cell_anchors(board, cells, train.final_wrist)))
    task = SequenceTask(inputs, train.final_wrist, val_inputs, val.final_wrist, train_config.early_weight, cells)
    result = fit(model, task, train_config, state_dir=state_dir, progress=progress, on_epoch_end=on_epoch_end,
                 label=f"{kind}[{model_config.input}]")
    if kind == "posterior":
        inputs_report["calibration"] = calibrate(model, val_inputs, val.final_wrist,
                                                 cell_indices(dataset.meta.board, model_config, val.target_cell))
    return _checkpoint(kind, model, model_config, train_config, result, dataset, wrist, inputs_report)


def _checkpoint(kind: str, model: RecurrentTarget, model_config: RecurrentModelConfig,
                train_config: RecurrentTrainConfig, result: FitResult, dataset: Dataset, wrist: Checkpoint | None,
                report: dict) -> Checkpoint:
    return Checkpoint(
        model=model,
        kind=kind,
        channels=feature_channels(model_config.feature_set) if model_config.uses_raw else (),
        sample_rate_hz=dataset.meta.sample_rate_hz,
        data_hash=dataset.meta.content_hash,
        train_config=to_dict(train_config),
        history=result.history,
        metrics={"status": result.status, "fraction_reached": result.fraction_reached, "val_mm": result.best_val_mm,
                 "selection": result.selection, "selections": result.selection_summary(), **report},
        wrist=wrist if model_config.uses_positions else None,
        board=dataset.meta.board,  # the stream names cells on this board
    )
