"""Batch inference over whole episodes: wrist estimates at every frame, target predictions at
every frame once a window is full. The built-in kinds' batch predictions (``imureach.models.registry``),
also used by training (the target model's inputs); imports no training code."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from imureach.data.schema import IMU_CHANNELS
from imureach.features.mount import session_frames
from imureach.features.sets import select_channels
from imureach.models.armvec.torso import reads_torso, with_torso
from imureach.models.body import reference_body, with_body
from imureach.models.target import TargetModelConfig, assemble_inputs

if TYPE_CHECKING:
    from imureach.features.device import DeviceCalibration
    from imureach.models.checkpoint import Checkpoint


def step_inputs(config: TargetModelConfig, imu: np.ndarray, wrist_estimates: np.ndarray | None) -> np.ndarray:
    """(E, T, n_in) per-step model inputs from (E, T, 18) IMU values and (E, T, 3) wrist estimates."""
    raw = select_channels(imu, config.feature_set) if config.uses_raw else None
    return assemble_inputs(config, raw, wrist_estimates)


def windows_of(inputs: torch.Tensor, window: int) -> torch.Tensor:
    """(E, T, C) -> (E, T - H + 1, H, C) view: window w ends at frame w + H - 1."""
    return inputs.unfold(1, window, 1).permute(0, 1, 3, 2)


def mount_device(model) -> "DeviceCalibration | None":
    """The device calibration of a wrist module that reads the bands in the nominal mount's frames
    (``ArmVecModelConfig.mount_frame``); None for one that reads them as they come."""
    method = getattr(model, "device", None)
    return None if method is None else method()


def model_frames(checkpoint: "Checkpoint", imu: np.ndarray, session: np.ndarray | None = None) -> np.ndarray:
    """(E, T, 18) the IMU values as the wrist model reads them: as they come, or, for a mount-frame
    model, in the nominal mount's frames with each session's mount fitted from its own poses at rest
    (``session``: (E,) donning-session labels; None: the episodes are one session)."""
    device = mount_device(checkpoint.model)
    return imu if device is None else session_frames(imu, session, device)[0]


def wrist_inputs(checkpoint: "Checkpoint", imu: np.ndarray, body: np.ndarray | None = None,
                 torso: np.ndarray | None = None, session: np.ndarray | None = None) -> torch.Tensor:
    """(E * T, n_in) float32: a wrist model's inputs for (E, T, 18) IMU values: its channels, then,
    for a model with body inputs, ``body`` ((E, 3) or (3,) m, imureach.models.body; default the
    model's reference body), then, for a model with torso inputs, ``torso`` and its presence flag
    ((E, T, 9) TORSO_CHANNELS order; None, or NaN in a frame: absent there,
    imureach.models.armvec.torso); a model without torso inputs ignores ``torso``; ``session`` as in
    ``model_frames``."""
    imu = model_frames(checkpoint, imu, session)
    index = [IMU_CHANNELS.index(c) for c in checkpoint.channels]
    samples = np.ascontiguousarray(imu[..., index], dtype=np.float32)
    reference = reference_body(checkpoint.model)
    if reference is not None:
        samples = with_body(samples, reference if body is None else body)
    if reads_torso(checkpoint.model):
        samples = with_torso(samples, torso)
    return torch.from_numpy(np.ascontiguousarray(samples).reshape(-1, samples.shape[-1]))


@torch.no_grad()
def predict_wrist(checkpoint: "Checkpoint", imu: np.ndarray, body: np.ndarray | None = None,
                  batch: int = 65536, torso: np.ndarray | None = None,
                  session: np.ndarray | None = None) -> np.ndarray:
    """(E, T, 3) m wrist estimates for (E, T, 18) IMU values (IMU_CHANNELS order), from a model
    whose ``predict`` maps (N, C) samples to (N, 3) positions; ``body`` and ``torso`` as in
    ``wrist_inputs``."""
    flat = wrist_inputs(checkpoint, imu, body, torso, session)
    out = torch.cat([checkpoint.model.predict(flat[i:i + batch]) for i in range(0, len(flat), batch)])
    return out.numpy().reshape(imu.shape[:-1] + (3,))


@torch.no_grad()
def predict_targets(checkpoint: "Checkpoint", imu: np.ndarray, estimates: np.ndarray | None = None,
                    batch: int = 4096, body: np.ndarray | None = None) -> np.ndarray:
    """(E, T, 3) m target predictions at every frame t >= H - 1 (NaN before) for (E, T, 18) IMU values;
    ``estimates``: (E, T, 3) m wrist estimates, where the model reads them (default: its wrist
    model's, given ``body`` where it takes one)."""
    config: TargetModelConfig = checkpoint.model.config
    if config.uses_positions and estimates is None:
        estimates = predict_wrist(checkpoint.wrist, imu, body)
    raw_index = [IMU_CHANNELS.index(c) for c in checkpoint.channels]
    raw = imu[..., raw_index] if config.uses_raw else None
    inputs = torch.from_numpy(assemble_inputs(config, raw, estimates))
    windows = windows_of(inputs, config.window)
    flat = windows.reshape(-1, *windows.shape[2:])
    out = torch.cat([checkpoint.model.predict(flat[i:i + batch]) for i in range(0, len(flat), batch)])
    predictions = np.full(imu.shape[:-1] + (3,), np.nan, dtype=np.float32)
    predictions[:, config.window - 1:] = out.numpy().reshape(windows.shape[0], windows.shape[1], 3)
    return predictions


@torch.no_grad()
def predict_separated(checkpoint: "Checkpoint", imu: np.ndarray, shoulder: np.ndarray | None = None,
                      batch: int = 65536, body: np.ndarray | None = None,
                      torso: np.ndarray | None = None,
                      session: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(E, T, 3) wrist estimates and (E, T, 3) arm vectors, m, board frame, of a model that keeps the
    shoulder separate (its module's ``arm_vector`` and ``shoulder``, e.g. kind "armvec"), for
    (E, T, 18) IMU values; ``shoulder``: (E, T, 3) or (3,) m, board frame (default, and in rows of
    NaN, the model's own estimate); ``body``, ``torso`` and ``session`` as in ``wrist_inputs``."""
    flat = wrist_inputs(checkpoint, imu, body, torso, session)
    given = None if shoulder is None else torch.from_numpy(
        np.array(np.broadcast_to(np.asarray(shoulder, np.float32), imu.shape[:-1] + (3,))).reshape(-1, 3))
    model, arms, wrists = checkpoint.model, [], []
    for i in range(0, len(flat), batch):
        samples = flat[i:i + batch]
        arms.append(model.arm_vector(samples))
        wrists.append(arms[-1] + model.shoulder(samples, None if given is None else given[i:i + batch]))
    shape = imu.shape[:-1] + (3,)
    return torch.cat(wrists).numpy().reshape(shape), torch.cat(arms).numpy().reshape(shape)
