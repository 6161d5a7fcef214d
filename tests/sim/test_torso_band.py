"""The optional sternum band: the same reaches for the arm with it or without it, the physics of its
readings, its heading from the stance, and its lean from the trunk's shift of the shoulder."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from imureach.cli import main
from imureach.data.dataset import read_dataset, write_dataset
from imureach.data.schema import IMU_CHANNELS, TORSO_CHANNELS, TORSO_QUAT_COLUMNS
from imureach.errors import InputError
from imureach.sim.config import ImuConfig, ProtocolConfig, StanceConfig, TorsoConfig
from imureach.sim.imu import earth_field_uT
from imureach.sim.reach import shoulder_path
from imureach.sim.rotations import angle_between, axis_angle
from imureach.sim.simulator import Simulation, run_simulation, to_dataset
from imureach.sim.torso import pivot_path, torso_rotation
from tests.conftest import small_config

G = 9.80665
TORSO = TorsoConfig(enabled=True)
SHORT = ProtocolConfig(train_per_cell=1, test_per_cell=0, train_sessions=2, test_sessions=1, episode_length=60)


@pytest.fixture(scope="module")
def torso_sim() -> Simulation:
    return run_simulation(small_config(torso=TORSO))


@pytest.fixture(scope="module")
def ideal_torso_sim() -> Simulation:
    return run_simulation(small_config(torso=TORSO, imu=ImuConfig(enabled=False)))


def rest_frames(sim: Simulation) -> np.ndarray:
    """(E, K) mask of frames well before each episode's trunk starts to move."""
    return sim.timestamps_s < (sim.plan.trunk_onset_s - 0.05)[:, None]


def test_the_arm_records_the_same_reaches_with_the_torso_band(small_sim: Simulation, torso_sim: Simulation) -> None:
    for key, values in small_sim.imu.items():
        np.testing.assert_array_equal(torso_sim.imu[key], values)
    for name, values in small_sim.markers.items():
        np.testing.assert_array_equal(torso_sim.markers[name], values)
    np.testing.assert_array_equal(torso_sim.plan.target, small_sim.plan.target)
    np.testing.assert_array_equal(torso_sim.timestamps_s, small_sim.timestamps_s)
    two, three = to_dataset(small_sim), to_dataset(torso_sim)
    assert three.table.drop_columns(list(TORSO_CHANNELS + TORSO_QUAT_COLUMNS)).equals(two.table)
    assert (two.meta.schema_version, three.meta.schema_version) == (1, 2)
    assert "torso" not in two.meta.source["config"] and "torso" not in two.meta.source["device"]
    assert three.meta.source["config"]["torso"]["enabled"] is True and "torso" in three.meta.source["device"]


def test_torso_accelerometer_gyroscope_and_magnetometer_at_rest(ideal_torso_sim: Simulation,
                                                                torso_sim: Simulation) -> None:
    rest = rest_frames(ideal_torso_sim)
    assert rest.sum() > 1000
    accel, gyro, mag = (ideal_torso_sim.imu[f"torso_{s}"][rest] for s in ("accel", "gyro", "mag"))
    np.testing.assert_allclose(np.linalg.norm(accel, axis=1), G, atol=0.06)  # postural sway: < 0.05 m/s^2
    assert np.all(accel[:, 0] > 9.0)  # sensor x runs up the trunk
    assert np.abs(gyro).max() < 0.03  # rad/s: only the sway's rocking
    field = np.linalg.norm(earth_field_uT(ideal_torso_sim.config.magnetic_field))
    np.testing.assert_allclose(np.linalg.norm(mag, axis=1), field, rtol=1e-9)
    # the real part: the same within its noise once the device's true errors are undone
    device, noisy = torso_sim.device["torso"], {s: torso_sim.imu[f"torso_{s}"][rest] for s in ("accel", "gyro", "mag")}
    accel = (noisy["accel"] - device.accel_offset_m_s2) / device.accel_scale
    assert abs(np.median(np.linalg.norm(accel, axis=1)) - G) < 0.05  # turn-on offsets of 2 mg
    gyro = noisy["gyro"] - device.gyro_offset_rad_s
    assert np.median(np.abs(gyro)) < 0.01 and np.abs(noisy["gyro"]).mean() > 0.005  # offsets of 1.5 deg/s undone
    magnitude = np.linalg.norm(np.linalg.solve(device.soft_iron, (noisy["mag"] - device.hard_iron_uT).T), axis=0)
    assert abs(magnitude.mean() - field) < 0.2 and magnitude.std() < 1.0


def test_torso_gyroscope_integrates_to_its_rotation_during_the_reach(ideal_torso_sim: Simulation) -> None:
    rotation, omega, t = (ideal_torso_sim.sensor_rotation["torso"], ideal_torso_sim.imu["torso_gyro"],
                          ideal_torso_sim.timestamps_s)
    estimate = rotation[:, 0]
    for k in range(1, t.shape[1]):
        step = 0.5 * (omega[:, k - 1] + omega[:, k]) * (t[:, k] - t[:, k - 1])[:, None]
        angle = np.linalg.norm(step, axis=1)
        estimate = estimate @ axis_angle(step / np.maximum(angle, 1e-12)[:, None], angle)
    turned_deg = np.rad2deg(angle_between(rotation[:, 0], rotation[:, -1]))
    assert np.median(turned_deg) > 1.0 and turned_deg.max() > 5.0  # the trunk really leans and twists
    assert np.rad2deg(angle_between(estimate, rotation[:, -1])).max() < 0.1


def compass_heading_deg(sim: Simulation) -> np.ndarray:
    """(E,) heading (counter-clockwise, from magnetic north) of the torso sensor's z at the first frame,
    from its accelerometer and magnetometer alone: what a person's heading is to the band."""
    up = sim.imu["torso_accel"][:, 0] / np.linalg.norm(sim.imu["torso_accel"][:, 0], axis=1, keepdims=True)
    mag = sim.imu["torso_mag"][:, 0]
    north = mag - np.sum(mag * up, axis=1, keepdims=True) * up
    z = np.array([0.0, 0.0, 1.0])
    ahead = z - up[:, 2:] * up
    return np.rad2deg(np.arctan2(np.sum(np.cross(north, ahead) * up, axis=1), np.sum(north * ahead, axis=1)))


def truth_heading_deg(sim: Simulation) -> np.ndarray:
    """(E,) heading (counter-clockwise, from the board's +y) of the torso sensor's z at the first frame."""
    z = sim.sensor_rotation["torso"][:, 0, :, 2]
    return np.rad2deg(np.arctan2(-z[:, 0], z[:, 1]))


def test_torso_heading_differs_between_facing_and_turned_by_the_turn(ideal_torso_sim: Simulation) -> None:
    facing = StanceConfig(p_facing=1.0, p_turned=0.0, p_sitting=0.0, facing_yaw_std_deg=0.0)
    turned = StanceConfig(p_facing=0.0, p_turned=1.0, p_sitting=0.0, turned_min_deg=60.0, turned_max_deg=60.0)
    sims = [run_simulation(small_config(protocol=SHORT, torso=TORSO, imu=ImuConfig(enabled=False), stance=stance))
            for stance in (facing, turned)]
    turn = -60.0  # towards the reaching (left) arm's side: counter-clockwise is + (docs/simulator.md)
    for heading in (truth_heading_deg, compass_heading_deg):
        difference = heading(sims[1]) - heading(sims[0])
        np.testing.assert_allclose(difference, turn, atol=0.5)  # the sway's rocking differs, < 0.1 deg
    # facing the board squarely, the band's heading is its donning's turn on the chest only (3 deg std)
    assert np.abs(truth_heading_deg(sims[0])).max() < 12.0
    # in the default stances, each reach's heading is the stance's yaw within the donning's
    yaw = np.rad2deg(np.arctan2(-ideal_torso_sim.plan.forward[:, 0], ideal_torso_sim.plan.forward[:, 1]))
    assert np.abs(truth_heading_deg(ideal_torso_sim) - yaw).max() < 12.0
    assert set(ideal_torso_sim.torso.stance) == {"facing", "turned", "sitting"}


def test_torso_lean_moves_the_shoulder_as_the_trunk_shift_does(torso_sim: Simulation) -> None:
    torso, plan, t = torso_sim.torso, torso_sim.plan, torso_sim.timestamps_s
    segment = torso_rotation(torso, plan, t)
    shoulder = pivot_path(torso, plan, t) + np.einsum("ekij,ej->eki", segment, torso.shoulder_offset_m)
    gap_mm = 1000 * np.linalg.norm((shoulder - shoulder_path(plan, t))[..., :2], axis=-1)
    assert gap_mm[:, 0].max() < 0.1  # at rest: the arm's own shoulder, swaying as it does
    assert np.percentile(gap_mm, 95) < 5.0 and gap_mm.max() < 25.0  # while leaning: the arm's, horizontally
    # far targets make the trunk lean further
    right = np.cross(plan.forward, [0.0, 0.0, 1.0])
    flexion_deg = -np.rad2deg(np.sum(torso.bend * right, axis=1))
    ahead = np.sum(plan.trunk_shift * plan.forward, axis=1)
    assert np.corrcoef(ahead, flexion_deg)[0, 1] > 0.9
    assert 0.5 < np.median(flexion_deg) < 5.0 and flexion_deg.max() < 25.0


def test_torso_band_is_the_same_device_for_the_same_device_seed() -> None:
    first, second = (run_simulation(small_config(seed=seed, protocol=SHORT, torso=TORSO, device_seed=0))
                     for seed in (1, 2))
    assert first.device["torso"].to_dict() == second.device["torso"].to_dict()
    assert first.device["torso"].to_dict() != first.device["upper_arm"].to_dict()


def test_torso_dataset_round_trip(torso_sim: Simulation, tmp_path: Path) -> None:
    dataset = to_dataset(torso_sim)
    meta = write_dataset(dataset, tmp_path / "ds")
    back = read_dataset(tmp_path / "ds")
    assert back.has_torso and meta.schema_version == back.meta.schema_version == 2
    assert back.meta.channels == IMU_CHANNELS + TORSO_CHANNELS
    assert back.table.equals(dataset.table)
    readings = np.concatenate([torso_sim.imu[f"torso_{sensor}"] for sensor in ("gyro", "accel", "mag")], axis=-1)
    np.testing.assert_array_equal(back.torso(), readings.astype(np.float32))
    quat = back.torso_quat("test")
    assert quat.shape == (42, 120, 4) and np.allclose(np.linalg.norm(quat, axis=-1), 1.0, atol=1e-6)


def test_torso_config_is_checked() -> None:
    with pytest.raises(InputError, match=r"torso: axial_share must be \(low, high\)"):
        TorsoConfig(axial_share=(0.5, 0.2))
    with pytest.raises(InputError, match="torso: heights must rise"):
        TorsoConfig(sternum_height=0.5)


def test_simulate_torso_from_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ds"
    assert main(["simulate", "--campaign", "tiny", "--train-per-cell", "1", "--test-per-cell", "0",
                 "--train-sessions", "1", "--torso", "--out", str(out)]) == 0
    assert "bands: wrist, upper_arm, torso" in capsys.readouterr().out
    assert read_dataset(out).has_torso
    assert json.loads((out / "dataset.json").read_text())["schema_version"] == 2
    assert main(["simulate", "--torso", "--print-config"]) == 0
    assert json.loads(capsys.readouterr().out)["torso"]["enabled"] is True


def test_torso_off_writes_no_torso_section(small_sim: Simulation) -> None:
    config = dataclasses.asdict(small_sim.config)
    assert config["torso"]["enabled"] is False  # the config has it; dataset.json leaves it out
    assert "torso" not in to_dataset(small_sim).meta.source["config"]
