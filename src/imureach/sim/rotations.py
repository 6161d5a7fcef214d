"""Batched rotation helpers on (..., 3, 3) matrices whose columns are a frame's axes.

A rotation ``R`` maps vectors in a moving frame (segment or sensor) to the board frame:
``v_board = R @ v_frame``. Quaternions are (w, x, y, z), scalar first, with w >= 0.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def normalize(v: np.ndarray) -> np.ndarray:
    """Unit vectors along the last axis."""
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation by ``angle`` (rad) about unit ``axis`` (..., 3), Rodrigues' formula."""
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)[..., None, None]
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    k = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=-1).reshape(axis.shape[:-1] + (3, 3))
    eye = np.broadcast_to(np.eye(3), k.shape)
    return eye + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def rot_x(angle: np.ndarray) -> np.ndarray:
    return axis_angle(np.broadcast_to([1.0, 0.0, 0.0], np.shape(angle) + (3,)), angle)


def rot_y(angle: np.ndarray) -> np.ndarray:
    return axis_angle(np.broadcast_to([0.0, 1.0, 0.0], np.shape(angle) + (3,)), angle)


def rot_z(angle: np.ndarray) -> np.ndarray:
    return axis_angle(np.broadcast_to([0.0, 0.0, 1.0], np.shape(angle) + (3,)), angle)


def frame_from_axes(x_axis: np.ndarray, y_axis: np.ndarray, z_axis: np.ndarray) -> np.ndarray:
    """(..., 3, 3) matrix with the given (..., 3) axes as columns."""
    return np.stack([x_axis, y_axis, z_axis], axis=-1)


def to_quat_wxyz(matrices: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions (w, x, y, z), w >= 0, of (..., 3, 3) rotation matrices."""
    shape = matrices.shape[:-2]
    xyzw = Rotation.from_matrix(matrices.reshape(-1, 3, 3)).as_quat()
    wxyz = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    wxyz *= np.where(wxyz[:, :1] < 0, -1.0, 1.0)
    return wxyz.reshape(shape + (4,))


def from_quat_wxyz(quats: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of (..., 4) quaternions (w, x, y, z)."""
    shape = quats.shape[:-1]
    flat = np.asarray(quats, dtype=float).reshape(-1, 4)
    return Rotation.from_quat(flat[:, [1, 2, 3, 0]]).as_matrix().reshape(shape + (3, 3))


def rotation_vector(matrices: np.ndarray) -> np.ndarray:
    """(..., 3) axis * angle (rad) of (..., 3, 3) rotations: the matrix logarithm."""
    shape = matrices.shape[:-2]
    return Rotation.from_matrix(matrices.reshape(-1, 3, 3)).as_rotvec().reshape(shape + (3,))


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...) angle (rad) of the rotation taking (..., 3, 3) ``a`` to ``b``."""
    return np.linalg.norm(rotation_vector(np.swapaxes(a, -1, -2) @ b), axis=-1)


def from_rotation_vector(vectors: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations of (..., 3) axis * angle (rad): the matrix exponential."""
    shape = vectors.shape[:-1]
    return Rotation.from_rotvec(np.asarray(vectors, dtype=float).reshape(-1, 3)).as_matrix().reshape(shape + (3, 3))
