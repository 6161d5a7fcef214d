"""How a session put the bands on, from the elbow's two axes seen at rest.

The elbow turns the forearm about two axes: its hinge, fixed in the upper arm, and the forearm's
own long axis (pronation), fixed in the forearm. So for every pose the hinge as the upper-arm band
sees it, ``j1``, and the forearm's axis as the wrist band sees it, ``j2``, satisfy

    j1 . (R_upper^T R_wrist) j2 = 0,

where R_upper^T R_wrist is the wrist band's orientation relative to the upper-arm band's (the
axes stay perpendicular whatever the flexion and pronation). Over a session's poses at rest (each
reach's start and end: a few seconds) the two unit vectors that best satisfy it are the session's
mount (Laidig, Müller & Seel 2017 use the same two-axis constraint on gyroscope rates). The relative
orientation comes from each band's gravity and field at rest (TRIAD), after the device's own
errors are taken out (imureach.features.device).

What it fixes: the wrist band's tilt on the forearm (both cross axes: the forearm's direction is
``j2``), and the upper-arm band's turn about the arm and its tilt towards the hinge. What no joint
constraint shows: the upper-arm band's tilt within the arm's plane (about the hinge), and the wrist
band's turn about the forearm (one with pronation); the first is left at the nominal mount, the
second does not move the forearm's direction.

``canonical`` turns each band's vectors into the nominal mount's frame (docs/simulator.md: x along
the segment, z out of the skin), so that a model sees the same arm pose as the same readings from
session to session.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from imureach.data.schema import BANDS, IMU_CHANNELS
from imureach.errors import InputError
from imureach.features.device import QUIET_RAD_S, DeviceCalibration, quiet_mask

# the nominal mount in each band's sensor frame: the hinge along -y of the upper-arm band, the
# forearm along x of the wrist band (x along the segment, z out of the skin: docs/simulator.md, and
# how firmware/README.md says to wear them)
NOMINAL_HINGE = np.array([0.0, -1.0, 0.0])
NOMINAL_FOREARM = np.array([1.0, 0.0, 0.0])
NOMINAL_UPPER = np.array([1.0, 0.0, 0.0])
MIN_POSES = 120  # quiet samples (2 s of rest) before a session's own mount replaces the nominal
# The prior the fit starts from and shrinks to where few poses pin it: the donning spread about the
# nominal mount (docs/simulator.md: 12 deg about the segment, which turns the hinge in the upper-arm
# band's frame, and 3 deg about each cross axis, which tilts the forearm's axis), against the
# constraint's noise at rest (about 0.026 rms per sample, from the simulated sessions; the samples of
# one rest share their pose's error, so about POSE_SAMPLES of them count as one observation)
PRIOR_SD_RAD = {"hinge": np.deg2rad(12.0), "forearm": np.deg2rad(4.0)}
NOISE_RMS = 0.026
POSE_SAMPLES = 30
MAX_TILT_DEG = 35.0  # a fit farther than this from the nominal mount is a bad fit, not a band
FIT_TOLERANCE = 0.05  # rms of the constraint (about 3 deg) above which the poses do not agree on one mount


@dataclass(frozen=True)
class Mount:
    """One session's mount: the hinge in the upper-arm band's frame and the forearm's axis in the
    wrist band's (unit vectors), ``poses`` the quiet samples it was fitted from (0: nominal)."""

    hinge: np.ndarray = field(default_factory=NOMINAL_HINGE.copy)
    forearm: np.ndarray = field(default_factory=NOMINAL_FOREARM.copy)
    poses: int = 0
    rms: float = 0.0

    @property
    def fitted(self) -> bool:
        return self.poses > 0

    def rotations(self) -> tuple[np.ndarray, np.ndarray]:
        """(3, 3) rotations from the upper-arm band's and the wrist band's frame into the nominal ones."""
        upper = NOMINAL_UPPER - (NOMINAL_UPPER @ self.hinge) * self.hinge
        upper /= np.linalg.norm(upper)
        to_upper = np.stack([upper, -self.hinge, np.cross(upper, -self.hinge)])
        return to_upper, _shortest_rotation(self.forearm, NOMINAL_FOREARM)


def _shortest_rotation(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(3, 3) the smallest rotation taking unit ``source`` to unit ``target``."""
    axis = np.cross(source, target)
    sin, cos = np.linalg.norm(axis), float(source @ target)
    if sin < 1e-12:
        return np.eye(3)
    k = axis / sin
    skew = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + sin * skew + (1.0 - cos) * skew @ skew


def attitude(accel: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """(..., 3, 3) sensor-to-earth rotations (east, north, up) from corrected accel and mag at rest."""
    up = accel / np.linalg.norm(accel, axis=-1, keepdims=True)
    east = np.cross(mag, up)
    east /= np.linalg.norm(east, axis=-1, keepdims=True)
    return np.stack([east, np.cross(up, east), up], axis=-2)


def _attitude_one(accel: list[float], mag: list[float]) -> tuple[tuple[float, ...], ...]:
    """``attitude`` of one band's one sample in plain floats (its rows east, north, up): on the
    60 Hz path, a few microseconds where array operations on 3 numbers cost tens."""
    norm = math.sqrt(accel[0] ** 2 + accel[1] ** 2 + accel[2] ** 2)
    up = (accel[0] / norm, accel[1] / norm, accel[2] / norm)
    east = _cross_one(mag, up)
    norm = math.sqrt(east[0] ** 2 + east[1] ** 2 + east[2] ** 2)
    east = (east[0] / norm, east[1] / norm, east[2] / norm)
    return east, _cross_one(up, east), up


def _cross_one(a, b) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _relative_one(upper, wrist) -> list[float]:
    """The 9 entries, row-major, of upper^T @ wrist for two ``_attitude_one`` frames."""
    return [sum(upper[k][i] * wrist[k][j] for k in range(3)) for i in range(3) for j in range(3)]


def relative_rotations(corrected: np.ndarray) -> np.ndarray:
    """(N, 3, 3) the wrist band's orientation in the upper-arm band's frame, from (N, 18) corrected
    samples at rest."""
    frames = {}
    for band in ("upper_arm", "wrist"):
        start = IMU_CHANNELS.index(f"{band}_accel_x")
        frames[band] = attitude(corrected[:, start:start + 3], corrected[:, start + 3:start + 6])
    return np.einsum("nji,njk->nik", frames["upper_arm"], frames["wrist"])


class MountStatistic:
    """What a session's poses at rest tell of its mount, kept as one (3, 3, 3, 3) sum: the least-squares
    constraint over N poses, sum_n (j1 . R_n j2)^2, is a quartic form in (j1, j2) whose coefficients
    are sum_n R_n[a, i] R_n[b, k]. So a stream adds each pose at constant cost and refits at any time,
    and the batch fit over a session is the same fit over the same poses."""

    def __init__(self) -> None:
        self.moments = np.zeros((3, 3, 3, 3))
        self.poses = 0

    def add(self, relative: np.ndarray) -> "MountStatistic":
        """Add (N, 3, 3) or (3, 3) relative rotations at rest (``relative_rotations``)."""
        relative = np.asarray(relative, dtype=np.float64).reshape(-1, 3, 3)
        self.moments += np.einsum("nai,nbk->aibk", relative, relative)
        self.poses += len(relative)
        return self

    def fit(self, rounds: int = 1000, tolerance: float = 1e-15) -> "Mount":
        """The mount that best satisfies the constraint, from the nominal mount; the nominal one with
        fewer than MIN_POSES poses or where the poses do not agree on one."""
        if self.poses < MIN_POSES:
            return Mount()
        hinge, forearm = _gauss_newton(self.moments, *_axes(Mount()), rounds, tolerance)
        return self.checked(hinge, forearm)

    def checked(self, hinge: np.ndarray, forearm: np.ndarray) -> "Mount":
        """The mount of these axes, or the nominal one where the poses do not agree on it (the
        constraint's rms above FIT_TOLERANCE) or it lies farther than MAX_TILT_DEG from the nominal."""
        if self.poses < MIN_POSES:
            return Mount()
        rms = float(np.sqrt(max(_objective(self.moments, hinge, forearm), 0.0) / self.poses))
        tilt = max(_angle_deg(hinge, NOMINAL_HINGE), _angle_deg(forearm, NOMINAL_FOREARM))
        if not (rms <= FIT_TOLERANCE and tilt <= MAX_TILT_DEG):  # NaN (damaged poses) fails too
            return Mount()
        return Mount(hinge, forearm, self.poses, rms)


def fit_mount(relative: np.ndarray) -> Mount:
    """The session's mount from (N, 3, 3) relative rotations at rest (``MountStatistic``)."""
    return MountStatistic().add(relative).fit()


def _axes(mount: Mount) -> tuple[np.ndarray, np.ndarray]:
    return mount.hinge, mount.forearm


def _objective(moments: np.ndarray, hinge: np.ndarray, forearm: np.ndarray) -> float:
    return float(np.einsum("aibk,a,i,b,k->", moments, hinge, forearm, hinge, forearm))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b, -1.0, 1.0))))


def _gauss_newton(moments: np.ndarray, hinge: np.ndarray, forearm: np.ndarray, rounds: int, tolerance: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton steps on both axes at once (each on its sphere, in the plane tangent to it), until
    neither moves by more than ``tolerance`` (a cosine's distance from 1) or ``rounds`` pass. Every
    sum the step needs is a contraction of the moments, so a step costs the same for any number of
    poses; near the fit it converges quadratically (the constraint holds up to noise there)."""
    for _ in range(rounds):
        new_hinge, new_forearm = _gauss_newton_step(moments, hinge, forearm)
        moved = max(1.0 - abs(new_hinge @ hinge), 1.0 - abs(new_forearm @ forearm))
        hinge, forearm = new_hinge, new_forearm
        if moved <= tolerance:
            break
    return hinge, forearm


def _tangent(unit: np.ndarray) -> np.ndarray:
    """(3, 2) an orthonormal basis of the plane perpendicular to ``unit``."""
    helper = np.eye(3)[int(np.argmin(np.abs(unit)))]
    first = np.array(_cross_one(unit, helper))
    first /= math.sqrt(first @ first)
    return np.column_stack([first, _cross_one(unit, first)])


def _gauss_newton_step(moments: np.ndarray, hinge: np.ndarray, forearm: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """One step on r_n = hinge . R_n forearm, with the prior about the nominal mount (PRIOR_SD_RAD)
    as two more residuals: with u_n = R_n forearm and v_n = R_n^T hinge, the normal equations need
    sum u u^T, sum v v^T and sum u v^T, each a contraction of the moments."""
    # the contractions as (9, 9) products: einsum's overhead is most of a step's cost on the 60 Hz path
    uu = (moments.transpose(0, 2, 1, 3).reshape(9, 9) @ np.outer(forearm, forearm).reshape(9)).reshape(3, 3)
    vv = (moments.transpose(1, 3, 0, 2).reshape(9, 9) @ np.outer(hinge, hinge).reshape(9)).reshape(3, 3)
    uv = (moments.transpose(0, 3, 1, 2).reshape(9, 9) @ np.outer(forearm, hinge).reshape(9)).reshape(3, 3)
    a, b = _tangent(hinge), _tangent(forearm)
    normal = np.empty((4, 4))
    normal[:2, :2], normal[:2, 2:], normal[2:, 2:] = a.T @ uu @ a, a.T @ uv @ b, b.T @ vv @ b
    normal[2:, :2] = normal[:2, 2:].T
    gradient = np.concatenate([a.T @ uu @ hinge, b.T @ vv @ forearm])
    weight = POSE_SAMPLES * NOISE_RMS**2 / np.array([PRIOR_SD_RAD["hinge"]] * 2 + [PRIOR_SD_RAD["forearm"]] * 2) ** 2
    normal = normal + np.diag(weight)
    gradient = gradient + weight * np.concatenate([a.T @ (hinge - NOMINAL_HINGE), b.T @ (forearm - NOMINAL_FOREARM)])
    step = np.linalg.solve(normal, -gradient)
    new_hinge, new_forearm = hinge + a @ step[:2], forearm + b @ step[2:]
    return new_hinge / np.linalg.norm(new_hinge), new_forearm / np.linalg.norm(new_forearm)


def canonical(corrected: np.ndarray, mount: Mount) -> np.ndarray:
    """(..., 18) corrected IMU_CHANNELS -> the same vectors in the nominal mount's frames."""
    out = np.array(corrected, dtype=np.float64)
    for band, rotation in zip(("upper_arm", "wrist"), mount.rotations()):
        start = IMU_CHANNELS.index(f"{band}_gyro_x")
        for k in range(3):
            block = slice(start + 3 * k, start + 3 * k + 3)
            out[..., block] = out[..., block] @ rotation.T
    return out


def session_frames(imu: np.ndarray, session: np.ndarray | None, device: DeviceCalibration
                   ) -> tuple[np.ndarray, dict]:
    """(E, T, 18) raw IMU_CHANNELS -> (E, T, 18) float32 in the nominal mount's frames, each donning
    session's mount fitted from its own poses at rest (``session``: (E,) labels; None: the episodes
    are one session), and {session: Mount}."""
    imu = np.asarray(imu)
    labels = np.zeros(len(imu), dtype=int) if session is None else np.asarray(session)
    if len(labels) != len(imu):
        raise InputError(f"one session label per episode: {len(labels)} labels for {len(imu)} episodes")
    corrected = device.correct(imu)
    out = np.empty(imu.shape, dtype=np.float32)
    mounts = {}
    for label in np.unique(labels):
        mine = labels == label
        samples = corrected[mine].reshape(-1, corrected.shape[-1])
        quiet = quiet_mask(imu[mine].reshape(-1, imu.shape[-1])) & np.all(np.isfinite(samples), axis=1)
        mounts[label.item() if hasattr(label, "item") else label] = mount = fit_mount(
            relative_rotations(samples[quiet]))
        out[mine] = canonical(corrected[mine], mount)
    return out, mounts


class MountTracker:
    """The mount as a stream learns it: every sample at rest adds its pose (``MountStatistic``), and
    every ``refit_every`` new poses after the first MIN_POSES the working fit takes one of the batch
    fit's Gauss-Newton steps (which converge in about three, and the fit moves little between
    refits) and, checked as the batch fit checks it, becomes the mount. Until then, the nominal
    mount; ``fixed`` (a mount fitted elsewhere, e.g. a calibration) is used as it is and never
    refitted.

    One sample at a time on the 60 Hz path: each of the six (band, sensor) vectors is corrected and
    turned by one affine map, A (v - c), with A the mount's rotation times the device's scale or iron
    matrix (rebuilt when the mount changes): the same arithmetic as ``DeviceCalibration.correct``
    then ``canonical``, in one small batched product.

    A refit (about 0.25 ms, against 15 us for a pose) waits for ``settle``, which a stream calls
    once its prediction is out, so that it never lands on a sample's latency; a stream that never
    settles has it done before the next pose is added (the mount then changes one sample later)."""

    def __init__(self, device: DeviceCalibration, fixed: Mount | None = None, refit_every: int = 30) -> None:
        if tuple(IMU_CHANNELS[:9]) != tuple(f"{BANDS[0]}_{s}_{a}" for s in ("gyro", "accel", "mag") for a in "xyz"):
            raise AssertionError("MountTracker reads IMU_CHANNELS as (band, sensor, axis) blocks")
        self.device = device
        self.statistic = MountStatistic()
        self.learning = fixed is None
        self.refit_every = refit_every
        self._fitted_at = 0
        self._refit_due = False
        self.refused = 0  # refits whose poses did not agree on a mount (the nominal one kept)
        bands = [device.bands[band] for band in BANDS]
        # (2, 3, 3, 1) offsets and (2, 3, 3, 3) matrices per [band, sensor]: v -> matrix @ (v - offset)
        self._offset = np.stack([np.stack([b.gyro_offset_rad_s, b.accel_offset_m_s2, b.mag_centre_uT])
                                 for b in bands])[..., None]
        self._device = np.stack([np.stack([np.eye(3), np.diag(1.0 / b.accel_scale), b.mag_matrix]) for b in bands])
        self._upper, self._wrist = BANDS.index("upper_arm"), BANDS.index("wrist")
        self._working = _axes(Mount())
        self._use(fixed or Mount())

    def _use(self, mount: Mount) -> None:
        self.mount = mount
        to_band = dict(zip(("upper_arm", "wrist"), mount.rotations()))
        rotations = np.stack([to_band[band] for band in BANDS])  # (2, 3, 3), BANDS order
        self._affine = rotations[:, None] @ self._device  # (2, 3, 3, 3): the device's correction, then the turn

    def observe(self, raw: np.ndarray) -> None:
        """Take one (18,) raw sample: its pose joins the fit where both bands are still."""
        if not self.learning:
            return
        self.settle()
        blocks = np.asarray(raw, dtype=np.float64).reshape(2, 3, 3)
        turning = blocks[:, 0] ** 2
        if not (turning.sum(axis=1) < QUIET_RAD_S**2).all() or not np.isfinite(blocks).all():
            return
        corrected = (self._device[:, 1:] @ (blocks[:, 1:, :, None] - self._offset[:, 1:]))[..., 0]  # accel, mag
        upper, wrist = corrected[self._upper].tolist(), corrected[self._wrist].tolist()
        flat = np.array(_relative_one(_attitude_one(*upper), _attitude_one(*wrist)))
        self.statistic.moments += np.outer(flat, flat).reshape(3, 3, 3, 3)
        self.statistic.poses += 1
        if self.statistic.poses >= MIN_POSES and self.statistic.poses - self._fitted_at >= self.refit_every:
            self._fitted_at = self.statistic.poses
            self._refit_due = True

    @property
    def refit_due(self) -> bool:
        """Whether the last pose made a refit due that ``settle`` has not yet done."""
        return self._refit_due

    def settle(self) -> bool:
        """Do the refit the last pose made due, if any (True): one Gauss-Newton step of the working
        fit over every pose so far, which becomes the mount if it passes the batch fit's check."""
        if not self._refit_due:
            return False
        self._refit_due = False
        self._working = _gauss_newton_step(self.statistic.moments, *self._working)
        self._use(self.statistic.checked(*self._working))
        self.refused += not self.mount.fitted
        return True

    def canonical(self, raw: np.ndarray) -> np.ndarray:
        """(18,) raw -> float32 in the nominal mount's frames, with the current mount."""
        blocks = np.asarray(raw, dtype=np.float64).reshape(2, 3, 3, 1)
        return (self._affine @ (blocks - self._offset)).reshape(18).astype(np.float32)
