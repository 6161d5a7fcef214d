"""Training the arm-vector model: the wrist MLP's loop, curriculum and validation sessions, on the
label wrist - shoulder; then its shoulder head, on the shoulder marker, trained directly (no
curriculum: a stance is told as well at the first frame as at the last) and selected on the same
held-out sessions; the estimate's spread there is its uncertainty. With torso inputs the shoulder
head (which alone reads them) trains on samples of which a share is shown without the torso (its
flag 0, its readings 0), and, with mounting augmentation, with the torso band turned as if put on
otherwise; it validates with the torso present. The arm vector's network trains as without them."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch

from imureach.calibration.fit import HOLD_S
from imureach.config import to_dict
from imureach.data.dataset import Dataset
from imureach.errors import InputError
from imureach.features.device import DeviceCalibration, fit_device
from imureach.features.mount import session_frames
from imureach.features.sets import feature_channels
from imureach.models.armvec import ArmVecMLP, ArmVecModelConfig
from imureach.models.armvec.lean import select_lean
from imureach.models.armvec.torso import TORSO_WIDTH, with_torso
from imureach.models.checkpoint import Checkpoint
from imureach.train.augment import MountAugmentConfig, random_mounts
from imureach.train.data import EpisodeArrays, episode_arrays, split_by_session
from imureach.train.loop import EpochHook
from imureach.train.wrist import WristTask, WristTrainConfig, fit_per_frame, sample_features

SHOULDER = ("shoulder_x", "shoulder_y", "shoulder_z")


class TorsoAugment:
    """A batch's torso inputs (its last 10: gyroscope, accelerometer, magnetometer, flag) as if the
    sternum band had been put on otherwise, each sample's three vectors turned by one random
    rotation, N(0, ``mount_deg``) about each axis (0: not turned); then ``share`` of the samples
    without the torso, every one of the 10 set to 0, as a run time without it gives them."""

    def __init__(self, share: float, mount_deg: float = 0.0) -> None:
        self.share, self.mount = share, MountAugmentConfig(axial_std_deg=mount_deg, tilt_std_deg=mount_deg)

    def __call__(self, samples: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        out = samples.clone()
        if self.mount.axial_std_deg:
            rotation = random_mounts(len(samples), self.mount, generator).to(samples.dtype)  # new axes in old
            for start in range(-TORSO_WIDTH, -1, 3):
                out[:, start:start + 3] = torch.einsum("bji,bj->bi", rotation, samples[:, start:start + 3])
        dropped = torch.rand(len(samples), generator=generator) < self.share
        out[dropped, -TORSO_WIDTH:] = 0.0
        return out


class TorsoTask(WristTask):
    """The wrist task (the shoulder head's); with ``torso``, each training batch's torso inputs
    augmented (from a generator of its own, drawn only then: without it the batches are as before)."""

    def __init__(self, *args, torso: TorsoAugment | None = None) -> None:
        super().__init__(*args)
        self.torso = torso

    def batches(self, admitted: int, batch_size: int,
                rng: np.random.Generator) -> Iterator[dict[str, torch.Tensor]]:
        if self.torso is None:
            yield from super().batches(admitted, batch_size, rng)
            return
        generator = torch.Generator().manual_seed(int(rng.integers(2**62)))
        for batch in super().batches(admitted, batch_size, rng):
            yield {**batch, "imu": self.torso(batch["imu"], generator)}


class ArmVecTask(WristTask):
    """The wrist task on the arm vector: its ``wrist`` arrays hold wrist - shoulder (m); batches
    give it as ``arm``, and the validation error is the arm vector's (what selects the epoch)."""

    def batches(self, admitted: int, batch_size: int,
                rng: np.random.Generator) -> Iterator[dict[str, torch.Tensor]]:
        for batch in super().batches(admitted, batch_size, rng):
            yield {"imu": batch["imu"], "arm": batch["wrist"]}

    @torch.no_grad()
    def validation_error_mm(self, model: ArmVecMLP) -> float:
        predicted = model.arm_vector(self.val_features)
        return float(1000.0 * torch.linalg.vector_norm(predicted - self.val_wrist, dim=-1).mean())


def train_armvec(
    dataset: Dataset,
    model_config: ArmVecModelConfig = ArmVecModelConfig(),
    train_config: WristTrainConfig = WristTrainConfig(),
    state_dir: Path | None = None,
    progress: bool = True,
    on_epoch_end: EpochHook | None = None,
) -> Checkpoint:
    """Train on the dataset's training split, validating on held-out sessions' arm-vector error."""
    if model_config.torso_inputs:
        check_torso(dataset)
    arrays = episode_arrays(dataset, "train")
    device, mount_report = None, None
    if model_config.mount_frame:
        arrays, device, mount_report = in_mount_frame(arrays)
    shoulder = dataset.frames(SHOULDER, "train").astype(np.float32)
    train, val = split_by_session(dataclasses.replace(arrays, wrist=arrays.wrist - shoulder),
                                  train_config.val_sessions)
    prior = shoulder.reshape(-1, 3).astype(np.float64)

    def build(n_inputs: int) -> ArmVecMLP:
        model = ArmVecMLP(model_config, n_inputs)
        model.set_shoulder_prior(prior.mean(axis=0), prior.std(axis=0))
        if device is not None:
            model.set_device(device)
        return model

    body = model_config.body_inputs
    if body:
        check_bodies_vary(arrays)
    model, result = fit_per_frame(build, ArmVecTask, train, val, model_config.feature_set, train_config, state_dir,
                                  progress, on_epoch_end, f"armvec[{model_config.feature_set}]", body,
                                  model_inputs(model_config))
    head = None
    if model.shoulder_head is not None:
        labels = dataclasses.replace(arrays, wrist=shoulder)
        head = fit_shoulder_head(model, *split_by_session(labels, train_config.val_sessions), train_config,
                                 None if state_dir is None else state_dir / "shoulder", progress)
    lean = fit_trunk_lean(model, arrays, shoulder, train_config.val_sessions) if model_config.trunk_lean else None
    val_shoulder = split_by_session(dataclasses.replace(arrays, wrist=shoulder), train_config.val_sessions)[1].wrist
    # over the frames a calibration touch's hold averages (calibration.fit.held_estimate)
    slope = touch_slope(model, val, val_shoulder, max(1, round(HOLD_S * dataset.meta.sample_rate_hz)))
    return Checkpoint(
        model=model, kind="armvec", channels=feature_channels(model_config.feature_set),
        sample_rate_hz=dataset.meta.sample_rate_hz, data_hash=dataset.meta.content_hash,
        train_config=to_dict(train_config), history=result.history,
        metrics={"status": result.status, "fraction_reached": result.fraction_reached,
                 "val_mm": result.best_val_mm, "val_measures": "arm vector",
                 "shoulder_prior_m": prior.mean(axis=0).tolist(),
                 "shoulder_std_m": model.shoulder_std.tolist(),
                 # the training episodes' mean body (height, upper arm, forearm), m: what a person's arm
                 # length is measured against (imureach.calibration: the arm scale)
                 "training_body_m": train.body_m.astype(np.float64).mean(axis=0).tolist(),
                 **({} if head is None else {"shoulder": head}),
                 **({} if lean is None else {"trunk_lean": lean}),
                 "touch_slope": slope,
                 **({} if mount_report is None else {"mount": mount_report}),
                 "validation_sessions": sorted(int(s) for s in np.unique(val.session))},
    )


def in_mount_frame(arrays: EpisodeArrays) -> tuple[EpisodeArrays, DeviceCalibration, dict]:
    """The training episodes in the nominal mount's frames: the device's errors fitted on all of them,
    each donning's mount on its own poses at rest (imureach.features.mount); and what was fitted."""
    device = fit_device(arrays.imu)
    imu, mounts = session_frames(arrays.imu, arrays.donnings, device)
    fitted = [m for m in mounts.values() if m.fitted]
    report = {"donnings": len(mounts), "fitted": len(fitted),
              "constraint_rms": float(np.mean([m.rms for m in fitted])) if fitted else None}
    return dataclasses.replace(arrays, imu=imu), device, report


def fit_trunk_lean(model: ArmVecMLP, arrays: EpisodeArrays, shoulder: np.ndarray, val_sessions: int) -> dict:
    """Fit the model's trunk-lean estimator in place on the training sessions' torso readings and
    shoulder marker, its ridge chosen on the held-out sessions (their error at the reach's end
    against no lean, mm RMS); where none beats no lean the estimator stays zero (no lean added)."""
    fit_on, held_out = split_by_session(dataclasses.replace(arrays, wrist=shoulder), val_sessions)
    fit, report = select_lean((fit_on.torso, fit_on.wrist), (held_out.torso, held_out.wrist))
    if fit is not None:
        model.set_lean(fit)
    return report


def touch_slope(model: ArmVecMLP, val: EpisodeArrays, shoulder: np.ndarray, hold: int) -> dict:
    """How much farther apart the wrists of two reaches end than the model's arm vectors there say,
    on the held-out sessions (``val.wrist``: the arm vector, ``shoulder``: the (E, T, 3) m shoulder
    marker): the least-squares slope of the true wrist's change over the last ``hold`` frames,
    less the shoulder's place at the reach's start (and the trunk's lean the model estimates),
    against the model's arm vector there, both centred per session.

    Calibration touches measure a person's arm from these differences (imureach.calibration.fit:
    the arm scale); a model's estimates are pulled towards their mean (about 10 % on the default
    campaign), and the trunk carries the shoulder a little towards far targets, so the raw ratio
    overstates every arm by this slope, which the fit divides out."""
    inputs = torch.from_numpy(model_inputs(model.config)(val)[:, -hold:])
    with torch.no_grad():
        arm = model.arm_vector(inputs).numpy().astype(np.float64).mean(axis=1)
    reached = (val.wrist[:, -hold:] + shoulder[:, -hold:]).astype(np.float64).mean(axis=1) - shoulder[:, 0]
    fit = model.lean()
    if fit is not None and val.torso is not None:
        reached -= fit.predict(val.torso[:, -hold:], val.torso[:, :1]).mean(axis=1)
    centred_arm, centred_reached = _centred(arm, val.session), _centred(reached, val.session)
    slope = float((centred_arm * centred_reached).sum() / (centred_arm**2).sum())
    return {"slope": slope, "episodes": int(len(arm)), "hold_frames": hold}


def _centred(values: np.ndarray, session: np.ndarray) -> np.ndarray:
    """(E, 3) values less their session's mean."""
    out = np.array(values, dtype=np.float64)
    for s in np.unique(session):
        out[session == s] -= out[session == s].mean(axis=0)
    return out


def fit_shoulder_head(model: ArmVecMLP, train: EpisodeArrays, val: EpisodeArrays, train_config: WristTrainConfig,
                      state_dir: Path | None, progress: bool) -> dict:
    """Fit ``model.shoulder_head`` in place on ``train.wrist`` (the shoulder marker, m), select its
    epoch on ``val`` and set ``model.shoulder_std`` to its residual there (RMS per axis, m)."""
    config = dataclasses.replace(train_config, curriculum=dataclasses.replace(train_config.curriculum, enabled=False))
    feature_set = model.config.feature_set
    inputs = model_inputs(model.config)
    head, result = fit_per_frame(lambda n_inputs: model.shoulder_head, shoulder_task(model.config, config), train,
                                 val, feature_set, config, state_dir, progress, None, f"armvec[{feature_set}] shoulder",
                                 model.config.body_inputs, inputs)
    with torch.no_grad():
        estimate = head.predict(torch.from_numpy(inputs(val))).numpy()
    residual = (estimate - val.wrist).reshape(-1, 3).astype(np.float64)
    model.set_shoulder_prior(model.shoulder_mean.numpy(), np.sqrt((residual**2).mean(axis=0)))
    best = min(result.history, key=lambda h: h["val_mm"])
    return {"val_mm": result.best_val_mm, "best_epoch": int(best["epoch"]), "epochs": len(result.history)}


def model_inputs(config: ArmVecModelConfig):
    """arrays -> (E, T, n_in) float32: the model's inputs, its channels, the body if it reads it,
    then the torso's readings and flag if it reads them (imureach.models.armvec.torso)."""
    def inputs(arrays: EpisodeArrays) -> np.ndarray:
        samples = sample_features(arrays, config.feature_set, config.body_inputs)
        if not config.torso_inputs:
            return samples
        return with_torso(samples, arrays.torso)
    return inputs


def shoulder_task(config: ArmVecModelConfig, train_config: WristTrainConfig):
    """The shoulder head's task: its torso inputs augmented where the model reads them (turned where
    the training's mounting augmentation is on, and in the mount's frames, which fit the arm bands'
    mounts but not the sternum strap's)."""
    turned = train_config.mount_augment.enabled or config.mount_frame
    mount_deg = config.torso_mount_deg if turned else 0.0
    if not config.torso_inputs or not (config.torso_dropout or mount_deg):
        return TorsoTask
    return functools.partial(TorsoTask, torso=TorsoAugment(config.torso_dropout, mount_deg))


def check_torso(dataset: Dataset) -> None:
    """A model with torso inputs learns from the torso band only where the dataset has one."""
    if not dataset.has_torso:
        raise InputError("torso inputs need a dataset recorded with the torso band; this one has only the arm's "
                         "two bands; simulate or record it with the torso band (`imureach simulate --torso`), or "
                         "drop --torso-inputs")


def check_bodies_vary(arrays: EpisodeArrays, min_spread_m: float = 0.01) -> None:
    """A model with body inputs learns what the body changes only from bodies that differ."""
    spread = np.ptp(arrays.body_m, axis=0)
    if spread.min() < min_spread_m:
        people = len(np.unique(arrays.participant))
        raise InputError(f"body inputs need training participants whose height and segment lengths differ; the "
                         f"training split has {people} participant(s), spread {np.round(spread, 3).tolist()} m; "
                         "train on a population (`imureach simulate --campaign population`) or drop --body-inputs")
