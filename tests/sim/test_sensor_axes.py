"""The sensor axes and signs docs/dataset.md gives a writer are the simulator's: each band's x along
its segment, the faces it sits on, and what each sensor reads (ideal sensors, nominal mounting)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imureach.sim.config import ImuConfig, ProtocolConfig, SimulatorConfig
from imureach.sim.simulator import run_simulation, to_dataset


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.fixture(scope="module")
def dataset():
    protocol = ProtocolConfig(train_per_cell=1, test_per_cell=0, train_sessions=1, test_sessions=1)
    ideal = {"imu": ImuConfig(enabled=False), "mocap_noise_m": 0.0}  # no sensor or marker noise
    config = SimulatorConfig(seed=4, protocol=protocol, **ideal)
    nominal = dataclasses.replace(config.donning, axial_std_deg=0.0, tilt_std_deg=0.0, shift_std_m=0.0)
    return to_dataset(run_simulation(dataclasses.replace(config, donning=nominal)))


def _markers(dataset, name: str) -> np.ndarray:
    return dataset.frames(tuple(f"{name}_{a}" for a in "xyz"))


def _rotation(dataset, band: str) -> np.ndarray:
    """(E, T, 3, 3) sensor-to-board rotations from the quaternion columns (w, x, y, z)."""
    q = dataset.frames(tuple(f"{band}_quat_{c}" for c in "wxyz"))
    return Rotation.from_quat(q.reshape(-1, 4)[:, [1, 2, 3, 0]]).as_matrix().reshape(*q.shape[:2], 3, 3)


def test_each_band_sits_as_documented(dataset) -> None:
    shoulder, elbow, wrist = (_markers(dataset, m) for m in ("shoulder", "elbow", "wrist"))
    hinge = _unit(np.cross(wrist - shoulder, elbow - shoulder))  # n in docs/dataset.md
    upper, fore = _unit(elbow - shoulder), _unit(wrist - elbow)
    r_upper, r_wrist = _rotation(dataset, "upper_arm"), _rotation(dataset, "wrist")
    np.testing.assert_allclose(r_upper[..., 0], upper, atol=1e-4)  # x: shoulder to elbow
    np.testing.assert_allclose(r_upper[..., 1], -hinge, atol=1e-4)
    np.testing.assert_allclose(r_upper[..., 2], np.cross(hinge, upper), atol=1e-4)  # away from the forearm
    np.testing.assert_allclose(r_wrist[..., 0], fore, atol=1e-4)  # x: elbow to wrist
    z = r_wrist[..., 2]  # cos(p) (n x x) + sin(p) n: in the plane of those two, turned by pronation
    p = np.arctan2(np.sum(z * hinge, -1), np.sum(z * np.cross(hinge, fore), -1))
    expected = np.cos(p)[..., None] * np.cross(hinge, fore) + np.sin(p)[..., None] * hinge
    np.testing.assert_allclose(z, expected, atol=1e-4)
    assert 40 < np.degrees(np.median(p[:, -1])) < 100  # N(70, 15) deg at the target


@pytest.mark.parametrize("band", ["wrist", "upper_arm"])
def test_each_sensor_reads_as_documented(dataset, band: str) -> None:
    rotation = _rotation(dataset, band)
    reading = {s: dataset.frames(tuple(f"{band}_{s}_{a}" for a in "xyz")) for s in ("gyro", "accel", "mag")}
    field = np.asarray(dataset.meta.magnetic_field_uT)
    np.testing.assert_allclose(reading["mag"], np.einsum("etji,j->eti", rotation, field), atol=1e-3)  # R^T B
    still = np.linalg.norm(reading["gyro"], axis=-1) < 0.05  # frames before the reach: a = 0, f = -g
    up = np.einsum("etji,j->eti", rotation, [0.0, 0.0, 1.0])[still]  # board up, in sensor axes
    assert np.median(np.sum(reading["accel"][still] * up, -1)) == pytest.approx(9.81, abs=0.1)
    step = np.einsum("etji,etjk->etik", rotation[:, :-1], rotation[:, 1:])  # R(t)^T R(t + dt)
    turned = Rotation.from_matrix(step.reshape(-1, 3, 3)).as_rotvec().reshape(reading["gyro"][:, 1:].shape)
    mean_rate = 0.5 * (reading["gyro"][:, :-1] + reading["gyro"][:, 1:]) / dataset.meta.sample_rate_hz
    assert np.corrcoef(turned.ravel(), mean_rate.ravel())[0, 1] > 0.99  # right-hand rule, sensor axes
