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
    east = _cross(mag, up)
    east /= np.linalg.norm(east, axis=-1, keepdims=True)
    return np.stack([east, _cross(up, east), up], axis=-2)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross written out: the same values, several times quicker on one sample's vectors."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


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

    def fit(self, start: "Mount | None" = None, rounds: int = 1000, tolerance: float = 1e-15) -> "Mount":
        """The mount that best satisfies the constraint, from ``start`` (default the nominal mount);
        the nominal one with fewer than MIN_POSES poses or where the poses do not agree on one."""
        if self.poses < MIN_POSES:
            return Mount()
        hinge, forearm = _alternate(self.moments, *(_axes(start) if start and start.fitted else _axes(Mount())),
                                    rounds, tolerance)
        return self.checked(hinge, forearm)

    def checked(self, hinge: np.ndarray, forearm: np.ndarray) -> "Mount":
        """The mount of these axes, or the nominal one where the poses do not agree on it (the
        constraint's rms above FIT_TOLERANCE) or it lies farther than MAX_TILT_DEG from the nominal."""
        if self.poses < MIN_POSES:
            return Mount()
        rms = float(np.sqrt(max(_objective(self.moments, hinge, forearm), 0.0) / self.poses))
        tilt = max(_angle_deg(hinge, NOMINAL_HINGE), _angle_deg(forearm, NOMINAL_FOREARM))
        if rms > FIT_TOLERANCE or tilt > MAX_TILT_DEG:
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


def _alternate(moments: np.ndarray, hinge: np.ndarray, forearm: np.ndarray, rounds: int, tolerance: float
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
    first = np.cross(unit, helper)
    first /= np.linalg.norm(first)
    return np.stack([first, np.cross(unit, first)], axis=1)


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
    normal = np.block([[a.T @ uu @ a, a.T @ uv @ b], [b.T @ uv.T @ a, b.T @ vv @ b]])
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
    every ``step_every`` poses after the first MIN_POSES move the working fit by one of the batch
    fit's Gauss-Newton steps (which converge in about three, and the fit moves little between
    steps), and every ``refit_every`` new poses the working fit, checked as the batch fit checks
    it, becomes the mount.
    Until then, the nominal mount; ``fixed`` (a mount fitted elsewhere, e.g. a calibration) is used
    as it is and never refitted.

    One sample at a time on the 60 Hz path: the device's correction, the attitude and the rotation
    into the mount's frames run on the (band, sensor, axis) view of the 18 values, a few small
    array operations, the same arithmetic as ``DeviceCalibration.correct`` and ``canonical``."""

    def __init__(self, device: DeviceCalibration, fixed: Mount | None = None, refit_every: int = 30,
                 step_every: int = 10) -> None:
        if tuple(IMU_CHANNELS[:9]) != tuple(f"{BANDS[0]}_{s}_{a}" for s in ("gyro", "accel", "mag") for a in "xyz"):
            raise AssertionError("MountTracker reads IMU_CHANNELS as (band, sensor, axis) blocks")
        self.device = device
        self.statistic = MountStatistic()
        self.learning = fixed is None
        self.refit_every, self.step_every = refit_every, step_every
        self._fitted_at = 0
        self.refused = 0  # refits whose poses did not agree on a mount (the nominal one kept)
        bands = [device.bands[band] for band in BANDS]
        self._gyro_offset = np.stack([b.gyro_offset_rad_s for b in bands])  # (2, 3), BANDS order
        self._accel_offset = np.stack([b.accel_offset_m_s2 for b in bands])
        self._accel_scale = np.stack([b.accel_scale for b in bands])
        self._mag_centre = np.stack([b.mag_centre_uT for b in bands])
        self._mag_matrix = np.stack([b.mag_matrix for b in bands])  # (2, 3, 3)
        self._upper, self._wrist = BANDS.index("upper_arm"), BANDS.index("wrist")
        self._working = _axes(Mount())
        self._use(fixed or Mount())

    def _use(self, mount: Mount) -> None:
        self.mount = mount
        to_band = dict(zip(("upper_arm", "wrist"), mount.rotations()))
        self._rotations = np.stack([to_band[band] for band in BANDS])  # (2, 3, 3), BANDS order

    def _corrected(self, raw: np.ndarray) -> np.ndarray:
        """(2, 3, 3) [band, sensor, axis] the sample with the device's errors taken out, float64."""
        blocks = np.asarray(raw, dtype=np.float64).reshape(2, 3, 3)
        mag = np.einsum("bij,bj->bi", self._mag_matrix, blocks[:, 2] - self._mag_centre)
        return np.stack([blocks[:, 0] - self._gyro_offset, (blocks[:, 1] - self._accel_offset) / self._accel_scale,
                         mag], axis=1)

    def observe(self, raw: np.ndarray) -> None:
        """Take one (18,) raw sample: its pose joins the fit where both bands are still."""
        if not self.learning:
            return
        blocks = np.asarray(raw, dtype=np.float64).reshape(2, 3, 3)
        if not (np.all(np.linalg.norm(blocks[:, 0], axis=1) < QUIET_RAD_S) and np.all(np.isfinite(blocks))):
            return
        corrected = self._corrected(raw)
        frames = attitude(corrected[:, 1], corrected[:, 2])  # (2, 3, 3)
        relative = frames[self._upper].T @ frames[self._wrist]
        flat = relative.reshape(9)
        self.statistic.moments += np.outer(flat, flat).reshape(3, 3, 3, 3)
        self.statistic.poses += 1
        if self.statistic.poses < MIN_POSES:
            return
        if self.statistic.poses % self.step_every == 0:
            self._working = _gauss_newton_step(self.statistic.moments, *self._working)
        if self.statistic.poses - self._fitted_at >= self.refit_every:
            self._fitted_at = self.statistic.poses
            self._use(self.statistic.checked(*self._working))
            self.refused += not self.mount.fitted

    def canonical(self, raw: np.ndarray) -> np.ndarray:
        """(18,) raw -> float32 in the nominal mount's frames, with the current mount."""
        return np.einsum("bij,bsj->bsi", self._rotations, self._corrected(raw)).reshape(18).astype(np.float32)
