"""``filter_fk``: the classic, non-learned wrist estimate.

Each band's orientation comes from the ``ahrs`` package's Madgwick filter (gyroscope bias taken
from the resting start of each episode, magnetometer hard iron from a sphere fit over the
training data); a one-off calibration per donning session gives each segment's axis in its
sensor's frame and the shoulder's place (from the session's first episode, measured once by
motion capture, as a lab would in a calibration pose); then the paper's eq. (1)-(3) with the
participant's arm lengths give the wrist.
"""

from __future__ import annotations

import numpy as np

from imureach.data.meta import DatasetMeta
from imureach.data.schema import IMU_CHANNELS
from imureach.sim.arm import soechting_flanders_angles, soechting_flanders_wrist
from imureach.sim.rotations import from_quat_wxyz, normalize

BANDS = ("upper_arm", "wrist")
SEGMENTS = {"upper_arm": ("shoulder", "elbow"), "wrist": ("elbow", "wrist")}  # band -> (proximal, distal) marker
REST_FRAMES = 5  # every episode starts at rest: the gyroscope's bias is its mean there


def _block(imu: np.ndarray, band: str, sensor: str) -> np.ndarray:
    start = IMU_CHANNELS.index(f"{band}_{sensor}_x")
    return imu[..., start:start + 3].astype(np.float64)


def fit_sphere(points: np.ndarray) -> np.ndarray:
    """Centre (3,) of the sphere best through (N, 3) points: the magnetometer's hard-iron offset."""
    design = np.c_[2.0 * points, np.ones(len(points))]
    solution, *_ = np.linalg.lstsq(design, np.sum(points**2, axis=1), rcond=None)
    return solution[:3]


class FilterForwardKinematics:
    name = "filter_fk"

    def __init__(self, gain: float = 0.033) -> None:
        self.gain = gain

    def fit(self, train_imu: np.ndarray, meta: DatasetMeta) -> "FilterForwardKinematics":
        """Learn the magnetometers' hard iron from the training data; read the board's heading."""
        self.hard_iron_ = {band: fit_sphere(_block(train_imu, band, "mag").reshape(-1, 3)) for band in BANDS}
        field = np.asarray(meta.magnetic_field_uT, dtype=float)
        north = normalize(np.array([field[0], field[1], 0.0]))
        up = np.array([0.0, 0.0, 1.0])
        self.board_from_earth_ = np.stack([north, np.cross(up, north), up], axis=1)  # Madgwick's x north, z up
        self.sample_rate_hz_ = meta.sample_rate_hz
        self.participants_ = {p.name: p for p in meta.participants}
        return self

    def orientations(self, imu: np.ndarray, band: str) -> np.ndarray:
        """(E, T, 3, 3) sensor-to-board orientation estimates."""
        from ahrs.filters import Madgwick

        gyro, accel = _block(imu, band, "gyro"), _block(imu, band, "accel")
        mag = _block(imu, band, "mag") - self.hard_iron_[band]
        gyro = gyro - gyro[:, :REST_FRAMES].mean(axis=1, keepdims=True)
        out = np.empty(imu.shape[:2] + (3, 3))
        for e in range(len(imu)):
            quats = Madgwick(gyr=gyro[e], acc=accel[e], mag=mag[e], frequency=self.sample_rate_hz_, gain=self.gain).Q
            out[e] = self.board_from_earth_ @ from_quat_wxyz(quats)
        return out

    def predict(self, imu: np.ndarray, markers: dict[str, np.ndarray], session: np.ndarray,
                participant: np.ndarray) -> np.ndarray:
        """(E, T, 3) m wrist estimates; ``markers`` are used only in each session's first episode."""
        rotations = {band: self.orientations(imu, band) for band in BANDS}
        out = np.empty(imu.shape[:2] + (3,))
        for s in np.unique(session):
            episodes = np.flatnonzero(session == s)
            first = episodes[0]
            axes = {}
            for band in BANDS:
                proximal, distal = SEGMENTS[band]
                true_direction = normalize(markers[distal][first] - markers[proximal][first])  # (T, 3)
                # least-squares segment axis in the sensor frame over the calibration episode
                axes[band] = normalize(np.einsum("tji,tj->i", rotations[band][first], true_direction))
            shoulder = markers["shoulder"][first].mean(axis=0)
            person = self.participants_[str(participant[first])]
            upper = np.einsum("etij,j->eti", rotations["upper_arm"][episodes], axes["upper_arm"])
            fore = np.einsum("etij,j->eti", rotations["wrist"][episodes], axes["wrist"])
            forward = np.array([0.0, 1.0, 0.0])
            angles = soechting_flanders_angles(upper, fore, forward)
            out[episodes] = shoulder + soechting_flanders_wrist(*angles, person.upper_arm_m, person.forearm_m, forward)
        return out.astype(np.float32)
