"""The simulator's physics: identities every correct IMU and arm simulation must satisfy."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.sim.arm import (
    forward_kinematics,
    soechting_flanders_angles,
    soechting_flanders_wrist,
)
from imureach.sim.imu import earth_field_uT
from imureach.sim.rotations import angle_between, axis_angle, normalize
from imureach.sim.simulator import Simulation

G = 9.80665
BANDS = ("wrist", "upper_arm")


def rest_frames(sim: Simulation) -> np.ndarray:
    """(E, K) mask of frames well before each episode's motion onset."""
    return sim.timestamps_s < (sim.plan.trunk_onset_s - 0.05)[:, None]


@pytest.mark.parametrize("band", BANDS)
def test_accelerometer_reads_gravity_at_rest(ideal_sim: Simulation, small_sim: Simulation, band: str) -> None:
    rest = rest_frames(ideal_sim)
    assert rest.sum(axis=1).min() >= 1
    ideal = np.linalg.norm(ideal_sim.imu[f"{band}_accel"], axis=-1)
    per_episode = np.array([ideal[e, rest[e]].mean() for e in range(len(ideal)) if rest[e].sum() >= 4])
    assert len(per_episode) > len(ideal) // 2
    np.testing.assert_allclose(per_episode, G, atol=0.1)  # tremor: ~0.2 m/s^2 at 8-12 Hz
    assert abs(np.median(per_episode) - G) < 0.01
    # and the reading points up: the specific force, not gravity itself
    up = np.einsum("ekij,ekj->eki", ideal_sim.sensor_rotation[band], ideal_sim.imu[f"{band}_accel"])
    assert np.all(up[rest][:, 2] > 9.3)
    noisy = np.linalg.norm(small_sim.imu[f"{band}_accel"], axis=-1)
    noisy_mean = np.array([noisy[e, rest[e]].mean() for e in range(len(noisy))])
    assert abs(np.median(noisy_mean) - G) < 0.5  # factory offsets of tens of mg, 1 % scale error


@pytest.mark.parametrize("band", BANDS)
def test_gyroscope_integrates_to_the_true_orientation_change(ideal_sim: Simulation, band: str) -> None:
    rotation, omega, t = ideal_sim.sensor_rotation[band], ideal_sim.imu[f"{band}_gyro"], ideal_sim.timestamps_s
    estimate = rotation[:, 0]
    for k in range(1, t.shape[1]):
        step = 0.5 * (omega[:, k - 1] + omega[:, k]) * (t[:, k] - t[:, k - 1])[:, None]  # body-frame increment
        angle = np.linalg.norm(step, axis=1)
        estimate = estimate @ axis_angle(step / np.maximum(angle, 1e-12)[:, None], angle)
    error_deg = np.rad2deg(angle_between(estimate, rotation[:, -1]))
    turned_deg = np.rad2deg(angle_between(rotation[:, 0], rotation[:, -1]))
    assert np.median(turned_deg) > 20  # the reaches really rotate the sensors
    assert error_deg.max() < 0.5


@pytest.mark.parametrize("band", BANDS)
def test_magnetometer_magnitude_is_constant_up_to_the_iron_model(
    ideal_sim: Simulation, small_sim: Simulation, band: str
) -> None:
    field = np.linalg.norm(earth_field_uT(small_sim.config.magnetic_field))
    np.testing.assert_allclose(np.linalg.norm(ideal_sim.imu[f"{band}_mag"], axis=-1), field, rtol=1e-9)
    raw = small_sim.imu[f"{band}_mag"]
    device = small_sim.device[band]
    corrected = np.einsum("ij,ekj->eki", np.linalg.inv(device.soft_iron), raw - device.hard_iron_uT)
    magnitude = np.linalg.norm(corrected, axis=-1)
    assert abs(magnitude.mean() - field) < 0.1
    assert magnitude.std() < 1.0  # white noise of 0.6 uT per axis
    assert np.linalg.norm(raw, axis=-1).std() > 3 * magnitude.std()  # the iron really distorts


def test_wrist_marker_is_forward_kinematics_of_the_segments(small_sim: Simulation) -> None:
    arm, plan = small_sim.arm, small_sim.plan
    upper_arm, forearm = plan.upper_arm_m[:, None], plan.forearm_m[:, None]
    elbow, wrist = forward_kinematics(arm.shoulder, arm.upper, arm.fore, upper_arm, forearm)
    np.testing.assert_allclose(elbow, arm.elbow, atol=1e-9)
    np.testing.assert_allclose(wrist, arm.wrist, atol=1e-9)
    # the motion-capture markers are those joints plus sub-millimetre noise
    for name in ("shoulder", "elbow", "wrist"):
        error = np.linalg.norm(small_sim.markers[name] - getattr(arm, name), axis=-1)
        assert error.max() < 0.002 and 0.0002 < error.mean() < 0.0008
    segment = np.linalg.norm(small_sim.markers["elbow"] - small_sim.markers["shoulder"], axis=-1)
    np.testing.assert_allclose(segment, upper_arm.repeat(segment.shape[1], 1), atol=0.002)


def test_paper_equations_1_to_3_reproduce_the_wrist(small_sim: Simulation) -> None:
    arm = small_sim.arm
    forward = np.array([0.0, 1.0, 0.0])
    angles = soechting_flanders_angles(arm.upper[..., :, 0], arm.fore[..., :, 0], forward)
    relative = soechting_flanders_wrist(
        *angles, small_sim.plan.upper_arm_m[:, None], small_sim.plan.forearm_m[:, None], forward
    )
    np.testing.assert_allclose(relative, arm.wrist - arm.shoulder, atol=1e-9)


@pytest.mark.parametrize("band", BANDS)
def test_sensor_quaternions_agree_with_markers_and_donning(small_sim: Simulation, band: str) -> None:
    """The segment axis, seen from the sensor, is fixed within a session and changes between sessions."""
    arm = small_sim.arm
    start, end = (arm.elbow, arm.wrist) if band == "wrist" else (arm.shoulder, arm.elbow)
    axis_in_sensor = np.einsum("ekji,ekj->eki", small_sim.sensor_rotation[band], normalize(end - start))
    spread = np.rad2deg(np.arccos(np.clip(np.sum(axis_in_sensor * axis_in_sensor[:, :1], -1), -1, 1)))
    assert spread.max() < 1e-4
    session = small_sim.episodes.session
    per_episode = axis_in_sensor[:, 0]
    for s in np.unique(session):
        same = per_episode[session == s]
        assert np.abs(same - same[0]).max() < 1e-9
    firsts = np.array([per_episode[session == s][0] for s in np.unique(session)])
    between = np.rad2deg(np.arccos(np.clip(firsts @ firsts.T, -1, 1)))
    assert between[np.triu_indices(len(firsts), 1)].min() > 0.5


def test_ahrs_madgwick_recovers_true_orientations(small_sim: Simulation) -> None:
    """An orientation filter nobody here wrote, run on the simulated signals, finds the truth."""
    Madgwick = pytest.importorskip("ahrs.filters").Madgwick
    from imureach.sim.rotations import from_quat_wxyz

    heading = np.deg2rad(small_sim.config.magnetic_field.north_heading_deg)
    north, up = np.array([np.sin(heading), np.cos(heading), 0.0]), np.array([0.0, 0.0, 1.0])
    board_from_nwu = np.stack([north, np.cross(up, north), up], axis=1)  # Madgwick's earth frame: x north, z up
    errors = []
    for band in BANDS:
        device = small_sim.device[band]  # a calibrated device: factory offsets and iron removed
        for e in range(0, len(small_sim.episodes), 4):
            gyro = small_sim.imu[f"{band}_gyro"][e] - device.gyro_offset_rad_s
            accel = (small_sim.imu[f"{band}_accel"][e] - device.accel_offset_m_s2) / device.accel_scale
            mag = (np.linalg.inv(device.soft_iron) @ (small_sim.imu[f"{band}_mag"][e] - device.hard_iron_uT).T).T
            estimate = from_quat_wxyz(Madgwick(gyr=gyro, acc=accel, mag=mag, frequency=60.0, gain=0.033).Q)
            truth = board_from_nwu.T @ small_sim.sensor_rotation[band][e]
            errors.append(np.rad2deg(angle_between(estimate, truth)))
    errors = np.concatenate(errors)
    assert errors.mean() < 2.0
    assert np.percentile(errors, 99) < 5.0
