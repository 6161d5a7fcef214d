"""The torso band as inputs of the arm-vector model's shoulder head: how the body is turned and leaning.

A band on the sternum cannot tell where the person stands, but its accelerometer tells how the
trunk leans and its magnetometer, levelled by it, how the trunk is turned. A model with
``torso_inputs`` reads, after its channels (and body, if any), the torso band's sample as it is
(gyroscope rad/s, accelerometer m/s^2, magnetometer uT, sensor frame, TORSO_CHANNELS order) and
then a presence flag: 1 where the reading is whole, 0 where it is absent (a two-band device, a
dropped block), with every value 0. The shoulder head ignores the readings where the flag is 0
(its two-band path), so absent readings may hold anything. The same function serves training,
batch inference and streaming. (Derived features, the torso's tilt and heading or the arm's
heading relative to it, measured no better: docs/models.md.)
"""

from __future__ import annotations

import numpy as np

from imureach.data.schema import TORSO_CHANNELS

N_TORSO = len(TORSO_CHANNELS)  # 9
TORSO_WIDTH = N_TORSO + 1  # the inputs a model with torso inputs adds: the readings and the flag


def torso_features(torso: np.ndarray | None, shape: tuple[int, ...]) -> np.ndarray:
    """``shape + (10,)`` float32: the torso's 9 readings then the presence flag, for (``shape``, 9)
    readings in TORSO_CHANNELS order (None, or a row holding NaN or infinity: absent, every value 0)."""
    out = np.zeros(tuple(shape) + (TORSO_WIDTH,), dtype=np.float32)
    if torso is None:
        return out
    torso = np.asarray(torso, dtype=np.float32)
    present = np.isfinite(torso).all(axis=-1)
    out[..., :N_TORSO] = np.where(present[..., None], torso, np.float32(0.0))
    out[..., N_TORSO] = present
    return out


def reads_torso(model) -> bool:
    """Whether a wrist module reads the torso after its channels and body (its config's ``torso_inputs``)."""
    return bool(getattr(getattr(model, "config", None), "torso_inputs", False))


def with_torso(samples: np.ndarray, torso: np.ndarray | None) -> np.ndarray:
    """(..., C) samples -> (..., C + 10) float32: the torso's readings and flag (``torso_features``) appended."""
    return np.concatenate([samples.astype(np.float32), torso_features(torso, samples.shape[:-1])], axis=-1)
