"""Training the target predictors (the paper's map Phi): LSTM-Pos and the plain LSTM.

Training windows are S_H(t) for every t from H-1 to T-1 of each episode, labelled with the
episode's final wrist position; the reverse curriculum admits the earliest windows first.
Wrist estimates come from the frozen wrist model, run once over every frame (in-sample, as the
paper trains), or with ``oof_folds`` from wrist models retrained without each episode's session
(imureach.train.oof: inputs as good as those met at run time).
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
from imureach.models.inference import predict_wrist, step_inputs, windows_of
from imureach.models.target import TargetLSTM, TargetModelConfig
from imureach.train.curriculum import CurriculumConfig
from imureach.train.data import EpisodeArrays, episode_arrays, split_by_session
from imureach.train.loop import MAX_EPOCHS, EpochHook, TrainConfig, check_count, fit
from imureach.train.oof import error_mm, fold_estimates


@dataclass(frozen=True)
class TargetTrainConfig(TrainConfig):
    epochs: int = 14
    batch_size: int = 256
    learning_rate: float = 2e-3
    val_stride: int = 2  # validate on every other window (all windows in evaluation)
    window_stride: int = 1  # train on every n-th window (quick profiles)
    # the original runs admitted 2 windows per stage; 10 keeps training to minutes on 2 cores
    curriculum: CurriculumConfig = field(default_factory=lambda: CurriculumConfig(block=10, threshold_mm=120.0))
    # wrist estimates to train on: 0, the wrist model's own on its training sessions (the paper's);
    # K >= 2, out of fold from K wrist models retrained without each fold of sessions (imureach.train.oof)
    oof_folds: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_count("val_stride", self.val_stride, 1, MAX_EPOCHS)
        check_count("window_stride", self.window_stride, 1, MAX_EPOCHS)
        check_folds(self.oof_folds)


MAX_FOLDS = 100


def check_folds(oof_folds) -> None:
    """Refuse a fold count other than 0 (in-sample estimates) or 2 to MAX_FOLDS."""
    if isinstance(oof_folds, bool) or not isinstance(oof_folds, int) or oof_folds == 1 \
            or not 0 <= oof_folds <= MAX_FOLDS:
        raise InputError(f"training: oof_folds (--oof-folds) is {oof_folds!r}; expected 0 (the wrist model's "
                         f"in-sample estimates, as the paper trains) or 2 to {MAX_FOLDS} folds of sessions "
                         "(out-of-fold estimates, e.g. 5)")


class TargetTask:
    def __init__(self, inputs, labels, val_inputs, val_labels, window: int, val_stride: int,
                 window_stride: int = 1) -> None:
        self.window_stride = window_stride
        self.windows = windows_of(torch.from_numpy(inputs), window)
        self.labels = torch.from_numpy(labels)
        val_windows = windows_of(torch.from_numpy(val_inputs), window)[:, ::val_stride]
        self.val_windows = val_windows.reshape(-1, *val_windows.shape[2:])
        self.val_labels = torch.from_numpy(val_labels).repeat_interleave(val_windows.shape[1], dim=0)
        self.n_steps = self.windows.shape[1]

    def batches(self, admitted: int, batch_size: int, rng: np.random.Generator) -> Iterator[dict[str, torch.Tensor]]:
        kept = np.arange(0, admitted, self.window_stride)
        order = rng.permutation(self.windows.shape[0] * len(kept))
        e, w = np.divmod(order, len(kept))
        w = kept[w]
        for start in range(0, len(order), batch_size):
            ei, wi = torch.from_numpy(e[start:start + batch_size]), torch.from_numpy(w[start:start + batch_size])
            yield {"windows": self.windows[ei, wi], "target": self.labels[ei]}

    @torch.no_grad()
    def validation_error_mm(self, model: TargetLSTM) -> float:
        errors = []
        for start in range(0, len(self.val_windows), 2048):
            predicted = model.predict(self.val_windows[start:start + 2048])
            errors.append(torch.linalg.vector_norm(predicted - self.val_labels[start:start + 2048], dim=-1))
        return float(1000.0 * torch.cat(errors).mean())

    def baseline_error_mm(self, admitted: int) -> float:
        """Mean distance (mm) of the labels to their mean: every admitted window of an episode has its label."""
        labels = self.labels.double()
        return float(1000.0 * torch.linalg.vector_norm(labels - labels.mean(dim=0), dim=-1).mean())


def train_target(
    dataset: Dataset,
    wrist: Checkpoint | None,
    model_config: TargetModelConfig = TargetModelConfig(),
    train_config: TargetTrainConfig = TargetTrainConfig(),
    state_dir: Path | None = None,
    progress: bool = True,
    on_epoch_end: EpochHook | None = None,
) -> Checkpoint:
    if model_config.uses_positions and wrist is None:
        raise InputError(f"target model input {model_config.input!r} needs a wrist model (--wrist CKPT)")
    if wrist is not None:
        check_compatible(wrist, dataset.meta)
    arrays = episode_arrays(dataset, "train")
    train, val = split_by_session(arrays, train_config.val_sessions)
    estimates, inputs_report = wrist_estimates(dataset, wrist, model_config, train_config, train, val, progress)
    inputs = step_inputs(model_config, train.imu, estimates[0])
    val_inputs = step_inputs(model_config, val.imu, estimates[1])
    torch.manual_seed(train_config.seed)  # the seed fixes the initial weights too
    model = TargetLSTM(model_config, inputs.shape[-1])
    x_norm, y_norm = Normalizer().fit(inputs), Normalizer().fit(train.final_wrist)
    model.set_normalization(x_norm.mean_, x_norm.scale_, y_norm.mean_, y_norm.scale_)
    task = TargetTask(inputs, train.final_wrist, val_inputs, val.final_wrist, model_config.window,
                      train_config.val_stride, train_config.window_stride)
    result = fit(model, task, train_config, state_dir=state_dir, progress=progress,
                 on_epoch_end=on_epoch_end, label=f"{model_config.name}[{model_config.input}]")
    channels = feature_channels(model_config.feature_set) if model_config.uses_raw else ()
    return Checkpoint(
        model=model,
        kind="target",
        channels=channels,
        sample_rate_hz=dataset.meta.sample_rate_hz,
        data_hash=dataset.meta.content_hash,
        train_config=to_dict(train_config),
        history=result.history,
        metrics={"status": result.status, "fraction_reached": result.fraction_reached, "val_mm": result.best_val_mm,
                 "selection": result.selection, "selections": result.selection_summary(), **inputs_report},
        wrist=wrist if model_config.uses_positions else None,
        board=dataset.meta.board,  # the stream names cells on this board
    )


def wrist_estimates(dataset: Dataset, wrist: Checkpoint | None, model_config: TargetModelConfig,
                    train_config: TargetTrainConfig, train: EpisodeArrays, val: EpisodeArrays, progress: bool):
    """((E, T, 3) m estimates of ``train``, of ``val``), each None for a model that reads none, and
    the metrics saying how they were made (errors of the estimates, mm)."""
    if not model_config.uses_positions:
        return (None, None), {}
    if train_config.oof_folds == 0:
        # the torso where the wrist model reads it, each episode's donning where it fits the mount
        made = (predict_wrist(wrist, train.imu, train.body_m, torso=train.torso, session=train.donnings),
                predict_wrist(wrist, val.imu, val.body_m, torso=val.torso, session=val.donnings))
        errors = {"train_mm": error_mm(made[0], train.wrist), "val_mm": error_mm(made[1], val.wrist)}
        return made, {"wrist_inputs": {"mode": "in_sample", **errors}}
    folds = fold_estimates(dataset, wrist, train, val, train_config.oof_folds, train_config.val_sessions, progress)
    in_sample_mm = error_mm(predict_wrist(wrist, train.imu, train.body_m, torso=train.torso, session=train.donnings),
                            train.wrist)
    return (folds.train, folds.val), {"wrist_inputs": {**folds.report, "in_sample_train_mm": in_sample_mm}}
