"""The trunk's lean from the sternum band: how far the shoulder has moved since the reach began.

In a reach the trunk carries the shoulder towards the target (median 3 cm at the reach's end,
p90 5-7 cm on the default campaign): flexion at the hips and axial rotation, which turn the
sternum band. A shoulder given at run time (a profile, hand-overs, motion capture) is its place at
the reach's start; this adds the lean since then.

The estimate is linear in features of the band's reading now and at the reach's start (both
gyroscope rad/s, accelerometer m/s^2, magnetometer uT, sensor frame): the change of each reading,
the start reading, and the products of the accelerometer's and magnetometer's changes with their
start values. The products carry the rotation: a change in the band's frame (the trunk's tilt
and turn) maps into the board frame through the band's orientation at the start, which its
gravity and field readings give. Fitted by ridge regression on the training split's shoulder
marker; ridge, not a network, because it transfers to bodies never seen: measured on the
default campaign, the lean's error at the reach's end 23 / 31 / 22 mm for p1 (test) / p2 / p3
against 51 / 66 / 44 mm with no lean, where a 2 x 64 MLP on the same readings without the
products gave 25 / 34 / 25 mm and the shoulder head's own change 38 / 45 / 41.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.errors import InputError
from imureach.models.armvec.torso import N_TORSO

VECTORS = slice(3, 9)  # the band's accelerometer and magnetometer (after its gyroscope)
N_FEATURES = 2 * N_TORSO + 6 * 6  # changes, start readings, products of the vector changes and starts
RIDGE = 1.0  # on standardized features: the default campaign's 100 000 frames make it a light touch
# the ridges tried on the held-out sessions (select_lean); frames of one reach are much alike, so a
# small campaign needs far more shrinkage than its frame count suggests
RIDGES = (1.0, 10.0, 1e2, 1e3, 1e4, 1e5, 1e6)


def lean_features(torso: np.ndarray, start: np.ndarray) -> np.ndarray:
    """(..., N_FEATURES) float64 features of (..., 9) readings and (..., 9) start readings."""
    torso, start = np.asarray(torso, np.float64), np.broadcast_to(np.asarray(start, np.float64), np.shape(torso))
    change = torso - start
    products = change[..., VECTORS, None] * start[..., None, VECTORS]
    return np.concatenate([change, start, products.reshape(change.shape[:-1] + (36,))], axis=-1)


@dataclass(frozen=True)
class LeanFit:
    """The fitted estimator: feature mean and scale (N_FEATURES,), weights (N_FEATURES + 1, 3), m."""

    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray

    def predict(self, torso: np.ndarray, start: np.ndarray) -> np.ndarray:
        """(..., 3) m, board frame: the shoulder's displacement since the reading ``start``."""
        standardized = (lean_features(torso, start) - self.mean) / self.scale
        return standardized @ self.weights[:-1] + self.weights[-1]


def episode_starts(torso: np.ndarray) -> np.ndarray:
    """(E, T, 9): each episode's first reading, the start of its reach (episodes begin at rest)."""
    return np.broadcast_to(torso[:, :1], torso.shape)


def _design(torso: np.ndarray, shoulder_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, N_FEATURES) features and (N, 3) m lean of every usable frame (reading and marker present)."""
    torso, shoulder_m = np.asarray(torso, np.float64), np.asarray(shoulder_m, np.float64)
    if torso.ndim != 3 or torso.shape[-1] != N_TORSO or shoulder_m.shape != torso.shape[:2] + (3,):
        raise InputError(f"trunk lean: need (E, T, 9) readings and (E, T, 3) shoulder positions, got "
                         f"{torso.shape} and {shoulder_m.shape}")
    features = lean_features(torso, episode_starts(torso)).reshape(-1, N_FEATURES)
    target = (shoulder_m - shoulder_m[:, :1]).reshape(-1, 3)
    usable = np.isfinite(features).all(axis=1) & np.isfinite(target).all(axis=1)
    return features[usable], target[usable]


def end_error_mm(fit: LeanFit | None, torso: np.ndarray, shoulder_m: np.ndarray) -> float:
    """RMS error of the lean at each episode's last frame, mm ((E, T, 9), (E, T, 3) m); None: no lean."""
    lean = np.asarray(shoulder_m, np.float64)[:, -1] - np.asarray(shoulder_m, np.float64)[:, 0]
    estimate = 0.0 if fit is None else fit.predict(torso[:, -1], torso[:, 0])
    return float(1000 * np.sqrt(np.nanmean(np.sum((estimate - lean) ** 2, axis=-1))))


def select_lean(train: tuple[np.ndarray, np.ndarray], held_out: tuple[np.ndarray, np.ndarray],
                ridges: tuple[float, ...] = RIDGES) -> tuple[LeanFit | None, dict]:
    """The estimator fitted on ``train`` ((E, T, 9) readings, (E, T, 3) m shoulder) with the ridge
    of least error at the reach's end on ``held_out``; None where none beats no lean there."""
    without = end_error_mm(None, *held_out)
    scored = [(end_error_mm(fit, *held_out), ridge, fit) for ridge in ridges for fit in [fit_lean(*train, ridge)]]
    error, ridge, fit = min(scored, key=lambda item: item[0])
    report = {"val_end_mm": error, "val_end_without_mm": without, "ridge": ridge}
    return (fit, report) if error < without else (None, {**report, "used": False})


def fit_lean(torso: np.ndarray, shoulder_m: np.ndarray, ridge: float = RIDGE) -> LeanFit:
    """The estimator from (E, T, 9) readings and the (E, T, 3) m shoulder marker of the same
    episodes, each reach measured from its episode's first sample; frames with a reading or the
    marker missing are left out."""
    features, target = _design(torso, shoulder_m)
    if len(features) < N_FEATURES + 1:
        raise InputError(f"trunk lean: {len(features)} usable frames, too few to fit {N_FEATURES} features "
                         "(the torso band or the shoulder marker is missing in most episodes)")
    mean, scale = features.mean(axis=0), features.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    design = np.concatenate([(features - mean) / scale, np.ones((len(features), 1))], axis=1)
    penalty = ridge * np.eye(N_FEATURES + 1)
    penalty[-1, -1] = 0.0  # the intercept is not shrunk
    weights = np.linalg.solve(design.T @ design + penalty, design.T @ target)
    return LeanFit(mean, scale, weights)
