"""The torso band as inputs of the arm-vector model: how the body is turned and leaning.

A band on the sternum cannot tell where the person stands, but it tells how the trunk is turned
(the heading of its forward axis, from the magnetometer levelled by the accelerometer) and how it
leans (the direction of gravity in its frame). A model with ``torso_inputs`` reads, after its
channels (and body, if any), the features of one of the sets below and then a presence flag: 1
where the torso's reading is whole, 0 where it is absent (a two-band device, a dropped block),
with every feature 0. The model ignores the features where the flag is 0 (its two-band path), so
absent readings may hold anything.

Sets, each computed from one sample alone (the same function serves training, batch and streaming):

- ``"raw"`` (9): the torso band's gyroscope (rad/s), accelerometer (m/s^2) and magnetometer (uT),
  sensor frame, TORSO_CHANNELS order.
- ``"attitude"`` (5): the torso's tilt, the unit vector of the specific force in its frame (up at
  rest), and the heading of its forward axis (sensor z) from the levelled field, as (cos, sin).
- ``"relative"`` (9): ``"attitude"``, then each arm band's segment axis (sensor x) heading relative
  to the torso's, as (cos, sin): the arm's direction in the body's frame.
"""

from __future__ import annotations

import numpy as np

from imureach.data.schema import IMU_CHANNELS, TORSO_CHANNELS
from imureach.errors import InputError

TORSO_FEATURE_SETS = {"raw": 9, "attitude": 5, "relative": 9}  # name -> features (the flag not counted)
N_TORSO = len(TORSO_CHANNELS)
_EPS = 1e-9


def torso_width(feature_set: str) -> int:
    """Inputs a torso feature set adds to a model: its features and the presence flag."""
    if feature_set not in TORSO_FEATURE_SETS:
        raise InputError(f"unknown torso feature set {feature_set!r}; choose from {sorted(TORSO_FEATURE_SETS)}")
    return TORSO_FEATURE_SETS[feature_set] + 1


def torso_features(imu: np.ndarray, torso: np.ndarray | None, feature_set: str) -> np.ndarray:
    """(..., width) float32, the features then the presence flag, for (..., 18) arm values
    (IMU_CHANNELS order) and (..., 9) torso values (TORSO_CHANNELS order; None, or a row holding
    NaN: absent, every value 0)."""
    width = torso_width(feature_set)
    out = np.zeros(imu.shape[:-1] + (width,), dtype=np.float32)
    if torso is None:
        return out
    torso = np.asarray(torso, dtype=np.float32)
    present = np.isfinite(torso).all(axis=-1)
    clean = np.where(present[..., None], torso, np.float32(0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        features = _SETS[feature_set](np.asarray(imu, dtype=np.float32), clean)
    present &= np.isfinite(features).all(axis=-1)
    out[..., :-1] = np.where(present[..., None], features, np.float32(0.0))
    out[..., -1] = present
    return out


def _raw(imu: np.ndarray, torso: np.ndarray) -> np.ndarray:
    return torso


def _attitude(imu: np.ndarray, torso: np.ndarray) -> np.ndarray:
    up, north = _level(torso[..., 3:6], torso[..., 6:9])
    return np.concatenate([up, _heading(np.array([0.0, 0.0, 1.0], np.float32), up, north)], axis=-1)


def _relative(imu: np.ndarray, torso: np.ndarray) -> np.ndarray:
    attitude = _attitude(imu, torso)
    torso_heading = attitude[..., 3:5]
    parts = [attitude]
    for band in ("wrist", "upper_arm"):
        accel, mag = (imu[..., [IMU_CHANNELS.index(f"{band}_{sensor}_{a}") for a in "xyz"]]
                      for sensor in ("accel", "mag"))
        up, north = _level(accel, mag)
        arm = _heading(np.array([1.0, 0.0, 0.0], np.float32), up, north)
        parts.append(_minus(arm, torso_heading))
    return np.concatenate(parts, axis=-1).astype(np.float32)


_SETS = {"raw": _raw, "attitude": _attitude, "relative": _relative}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), np.float32(_EPS))


def _level(accel: np.ndarray, mag: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 3) up (the specific force's direction) and horizontal magnetic north, unit, sensor frame."""
    up = _unit(accel)
    return up, _unit(mag - np.sum(mag * up, axis=-1, keepdims=True) * up)


def _heading(axis: np.ndarray, up: np.ndarray, north: np.ndarray) -> np.ndarray:
    """(..., 2) (cos, sin) of the heading of the sensor ``axis`` ((3,), sensor frame) from magnetic
    north, counter-clockwise seen from above."""
    level = _unit(axis - np.sum(axis * up, axis=-1, keepdims=True) * up)
    cos = np.sum(level * north, axis=-1)
    sin = np.sum(up * np.cross(north, level), axis=-1)
    return np.stack([cos, sin], axis=-1).astype(np.float32)


def _minus(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(cos, sin) of angle a - angle b."""
    return np.stack([a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1],
                     a[..., 1] * b[..., 0] - a[..., 0] * b[..., 1]], axis=-1)


def torso_set(model) -> str | None:
    """The torso feature set a wrist module reads after its channels and body (its config's
    ``torso_features`` where ``torso_inputs`` is on), or None for a module without torso inputs."""
    config = getattr(model, "config", None)
    return config.torso_features if getattr(config, "torso_inputs", False) else None


def with_torso(samples: np.ndarray, imu: np.ndarray, torso: np.ndarray | None, feature_set: str) -> np.ndarray:
    """(..., C) samples -> (..., C + width) float32: the torso features (``torso_features``) appended."""
    return np.concatenate([samples.astype(np.float32), torso_features(imu, torso, feature_set)], axis=-1)
