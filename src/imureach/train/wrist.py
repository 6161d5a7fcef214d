"""Training the wrist-position MLP (the paper's map Gamma)."""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from imureach.config import to_dict
from imureach.data.dataset import Dataset
from imureach.features.normalizer import Normalizer
from imureach.features.sets import feature_channels, select_channels
from imureach.models.body import with_body
from imureach.models.checkpoint import Checkpoint
from imureach.models.wrist import WristMLP, WristModelConfig
from imureach.train.augment import MountAugmentConfig, MountAugmenter
from imureach.train.curriculum import CurriculumConfig
from imureach.train.data import EpisodeArrays, episode_arrays, split_by_session
from imureach.train.loop import SELECTIONS, EpochHook, FitResult, TrainConfig, fit


@dataclass(frozen=True)
class WristTrainConfig(TrainConfig):
    epochs: int = 30
    batch_size: int = 256
    curriculum: CurriculumConfig = field(default_factory=lambda: CurriculumConfig(block=10, threshold_mm=58.0))
    # training samples as if the bands had been put on otherwise (imureach.train.augment); off for
    # the paper's models
    mount_augment: MountAugmentConfig = field(default_factory=MountAugmentConfig)


class WristTask:
    """Frames of the training sessions; the curriculum admits the earliest frames of every episode.
    ``augment`` (a MountAugmenter) changes each training batch's samples, never the validation's."""

    def __init__(self, features: np.ndarray, wrist: np.ndarray, val_features: np.ndarray, val_wrist: np.ndarray,
                 augment: MountAugmenter | None = None):
        self.features, self.wrist = torch.from_numpy(features), torch.from_numpy(wrist)
        self.val_features = torch.from_numpy(val_features.reshape(-1, val_features.shape[-1]))
        self.val_wrist = torch.from_numpy(val_wrist.reshape(-1, 3))
        self.n_steps = features.shape[1]
        self.augment = augment

    def batches(self, admitted: int, batch_size: int, rng: np.random.Generator) -> Iterator[dict[str, torch.Tensor]]:
        episodes = self.features.shape[0]
        order = rng.permutation(episodes * admitted)
        e, k = np.divmod(order, admitted)
        # drawn only when augmenting, so that training without it sees the same order as before
        generator = torch.Generator().manual_seed(int(rng.integers(2**62))) if self.augment else None
        for start in range(0, len(order), batch_size):
            ei, ki = torch.from_numpy(e[start:start + batch_size]), torch.from_numpy(k[start:start + batch_size])
            samples = self.features[ei, ki]
            if self.augment is not None:
                samples = self.augment(samples, generator)
            yield {"imu": samples, "wrist": self.wrist[ei, ki]}

    @torch.no_grad()
    def validation_error_mm(self, model: WristMLP) -> float:
        predicted = model.predict(self.val_features)
        return float(1000.0 * torch.linalg.vector_norm(predicted - self.val_wrist, dim=-1).mean())

    def baseline_error_mm(self, admitted: int) -> float:
        """Mean distance (mm) of the admitted frames' labels to their mean."""
        labels = self.wrist[:, :admitted].reshape(-1, self.wrist.shape[-1]).double()
        return float(1000.0 * torch.linalg.vector_norm(labels - labels.mean(dim=0), dim=-1).mean())


def fit_per_frame(build: Callable[[int], torch.nn.Module], task_type: type[WristTask], train: EpisodeArrays,
                  val: EpisodeArrays, feature_set: str, train_config: TrainConfig, state_dir: Path | None,
                  progress: bool, on_epoch_end: EpochHook | None, label: str, body: bool = False,
                  inputs: Callable[[EpisodeArrays], np.ndarray] | None = None):
    """Fit a model of one sample (``build(n_inputs)``) on ``train.wrist``, validating on ``val``:
    the shared body of the wrist MLP's and the arm-vector model's training; (model, fit result).
    With ``body`` each sample ends with its participant's body (imureach.models.body); ``inputs``
    (arrays -> (E, T, n_in), the feature set's channels first) replaces ``sample_features``."""
    make = inputs or (lambda arrays: sample_features(arrays, feature_set, body))
    features, val_features = make(train), make(val)
    torch.manual_seed(train_config.seed)  # the seed fixes the initial weights too
    model = build(features.shape[-1])
    inputs, outputs = Normalizer().fit(features), Normalizer().fit(train.wrist)
    model.set_normalization(inputs.mean_, inputs.scale_, outputs.mean_, outputs.scale_)
    augment = getattr(train_config, "mount_augment", None)
    augmenter = MountAugmenter(augment, feature_channels(feature_set)) if augment and augment.enabled else None
    task = task_type(features, train.wrist, val_features, val.wrist, augmenter)
    result = fit(model, task, train_config, state_dir=state_dir, progress=progress, on_epoch_end=on_epoch_end,
                 label=label)
    return model, result


def sample_features(arrays: EpisodeArrays, feature_set: str, body: bool = False) -> np.ndarray:
    """(E, T, n_in) float32: a per-sample model's inputs, the feature set's channels, then with
    ``body`` the episode's participant's body (m)."""
    features = select_channels(arrays.imu, feature_set)
    return with_body(features, arrays.body_m) if body else features


def train_wrist(
    dataset: Dataset,
    model_config: WristModelConfig = WristModelConfig(),
    train_config: WristTrainConfig = WristTrainConfig(),
    state_dir: Path | None = None,
    progress: bool = True,
    on_epoch_end: EpochHook | None = None,
) -> Checkpoint:
    """Train on the dataset's training split, validating on held-out sessions."""
    return train_wrist_selections(dataset, model_config, train_config, state_dir, progress,
                                  on_epoch_end)[train_config.selection]


def train_wrist_selections(
    dataset: Dataset,
    model_config: WristModelConfig = WristModelConfig(),
    train_config: WristTrainConfig = WristTrainConfig(),
    state_dir: Path | None = None,
    progress: bool = True,
    on_epoch_end: EpochHook | None = None,
) -> dict[str, Checkpoint]:
    """One training run, a checkpoint per epoch-selection rule (``imureach.train.loop.SELECTIONS``),
    each with the weights its rule keeps; the configured rule's comes first."""
    arrays = episode_arrays(dataset, "train")
    train, val = split_by_session(arrays, train_config.val_sessions)
    model, result = fit_per_frame(lambda n: WristMLP(model_config, n), WristTask, train, val, model_config.feature_set,
                                  train_config, state_dir, progress, on_epoch_end, f"wrist[{model_config.feature_set}]")
    rules = [train_config.selection, *(rule for rule in SELECTIONS if rule != train_config.selection)]
    return {rule: _checkpoint(dataset, _with_weights(model, result.weights(rule)) if rule != result.selection
                              else model, train_config, result, rule, val) for rule in rules}


def _with_weights(model: WristMLP, weights: dict[str, torch.Tensor] | None) -> WristMLP:
    other = copy.deepcopy(model)
    if weights is not None:
        other.load_state_dict(weights)
    return other


def _checkpoint(dataset: Dataset, model: WristMLP, train_config: WristTrainConfig, result: FitResult, rule: str,
                val: EpisodeArrays) -> Checkpoint:
    return Checkpoint(
        model=model,
        kind="wrist",
        channels=feature_channels(model.config.feature_set),
        sample_rate_hz=dataset.meta.sample_rate_hz,
        data_hash=dataset.meta.content_hash,
        train_config=to_dict(dataclasses.replace(train_config, selection=rule)),
        history=result.history,
        metrics={"status": result.status, "fraction_reached": result.fraction_reached, "val_mm": result.val_mm(rule),
                 "selection": rule, "selections": result.selection_summary(),
                 "validation_sessions": sorted(int(s) for s in np.unique(val.session))},
    )
