"""The simulated campaign: protocol, distributions, anatomy, sensor quantisation, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from imureach.sim.config import PAPER_PARTICIPANTS, ImuConfig, SimulatorConfig
from imureach.sim.imu import IdealSignals, measure, sample_device
from imureach.sim.simulator import Simulation, run_simulation
from tests.conftest import small_config


@pytest.fixture(scope="module")
def default_sim() -> Simulation:
    return run_simulation(SimulatorConfig())


def test_default_protocol_is_the_papers(default_sim: Simulation) -> None:
    episodes = default_sim.episodes
    assert (episodes.split == "train").sum() == 840 and (episodes.split == "test").sum() == 336
    for split, per_cell in (("train", 20), ("test", 8)):
        cells, counts = np.unique(episodes.cell[episodes.split == split], return_counts=True)
        assert len(cells) == 42 and set(counts) == {per_cell}
    assert len(np.unique(episodes.session[episodes.split == "train"])) == 6
    assert len(np.unique(episodes.session[episodes.split == "test"])) == 3
    assert not set(episodes.session[episodes.split == "train"]) & set(episodes.session[episodes.split == "test"])
    assert default_sim.timestamps_s.shape == (1176, 120)


def test_targets_lie_in_their_cells(default_sim: Simulation) -> None:
    board, target = default_sim.config.board, default_sim.plan.target
    np.testing.assert_array_equal(board.cell_of(target[:, 0], target[:, 2]), default_sim.episodes.cell)
    centres = np.array([board.cell_centre(c) for c in default_sim.episodes.cell])
    assert np.abs(target[:, [0, 2]] - centres[:, [0, 2]]).max() <= board.cell_size_m / 2 - 0.01 + 1e-12
    assert np.all((-0.06 <= target[:, 1]) & (target[:, 1] <= -0.03))  # wrist in front of the touched point


def test_motion_timing_in_range(default_sim: Simulation) -> None:
    plan = default_sim.plan
    duration = plan.motion_end_s - plan.onset_s
    assert 0.1 <= plan.onset_s.min() and plan.onset_s.max() <= 0.5
    assert 0.7 - 1e-9 <= duration.min() and duration.max() <= 1.6 + 1e-9
    assert duration.std() > 0.1  # durations vary, longer reaches take longer
    distance = np.linalg.norm(plan.target - plan.wrist_start, axis=1)
    assert np.corrcoef(distance, duration)[0, 1] > 0.5
    assert plan.motion_end_s.max() <= 2.0 - 0.15 + 1e-9
    corrective = np.any(plan.primary_aim != plan.target, axis=1)
    assert 0.4 < corrective.mean() < 0.6


def test_hand_reaches_the_target_and_holds_with_tremor(default_sim: Simulation) -> None:
    wrist, plan, t = default_sim.arm.wrist, default_sim.plan, default_sim.timestamps_s
    assert np.linalg.norm(wrist[:, -1] - plan.target, axis=1).max() < 0.006  # sway + tremor only
    holding = t > plan.motion_end_s[:, None] + 0.02
    speed = np.linalg.norm(np.diff(wrist, axis=1), axis=2) / np.diff(t, axis=1)
    hold_speed = speed[holding[:, 1:]]
    assert hold_speed.max() < 0.05 and np.median(hold_speed) > 1e-4
    moving = (t[:, 1:] > plan.onset_s[:, None] + 0.2) & (t[:, 1:] < plan.motion_end_s[:, None] - 0.3)
    assert np.median(speed[moving]) > 0.3


def test_body_and_arm_vary_like_people(default_sim: Simulation) -> None:
    arm, plan = default_sim.arm, default_sim.plan
    reach = np.linalg.norm(arm.wrist - arm.shoulder, axis=-1) / (plan.upper_arm_m + plan.forearm_m)[:, None]
    assert reach.min() > 0.28 and reach.max() < 0.97  # never through the shoulder, never over-stretched
    assert arm.wrist[..., 1].max() < -0.01  # the hand never passes through the board
    shoulder_travel = np.linalg.norm(arm.shoulder[:, -1] - arm.shoulder[:, 0], axis=1)
    assert 0.01 < np.median(shoulder_travel) < 0.10  # trunk involvement: a few cm
    assert np.rad2deg(plan.swivel_end_rad).std() > 8  # elbow swivel differs between reaches
    start_wrist = plan.wrist_start - plan.shoulder_rest
    assert np.linalg.norm(start_wrist, axis=1).std() > 0.05  # several start poses
    yaw = np.rad2deg(np.arctan2(-plan.forward[:, 0], plan.forward[:, 1]))
    assert yaw.min() < -80 and np.mean(np.abs(yaw) < 30) > 0.5  # mostly facing, some turned ~90 deg
    sitting = plan.shoulder_rest[:, 2] < 0.19  # standing shoulders are 0.23 m above the board centre
    assert 0.1 < sitting.mean() < 0.3


def test_humeral_rotation_and_pronation_change_during_the_reach(default_sim: Simulation) -> None:
    arm = default_sim.arm
    # twist of the forearm about its own axis relative to the upper arm's hinge axis
    hinge = arm.upper[..., :, 2]
    fore_y, fore_z = arm.fore[..., :, 1], arm.fore[..., :, 2]
    twist = np.rad2deg(np.arctan2(np.sum(hinge * fore_y, -1), np.sum(hinge * fore_z, -1)))
    change = np.abs((twist[:, -1] - twist[:, 0] + 180) % 360 - 180)
    assert np.median(change) > 10


def test_sample_times_jitter_around_60_hz(default_sim: Simulation) -> None:
    steps = np.diff(default_sim.timestamps_s, axis=1)
    assert steps.min() > 0.5 / 60 and steps.max() < 1.5 / 60
    assert abs(steps.mean() - 1 / 60) < 1e-4 and steps.std() > 1e-4


def test_same_seed_same_output_and_streams_are_independent() -> None:
    first, again = run_simulation(small_config(seed=3)), run_simulation(small_config(seed=3))
    for key in first.imu:
        np.testing.assert_array_equal(first.imu[key], again.imu[key])
    other = run_simulation(small_config(seed=4))
    assert not np.array_equal(first.markers["wrist"], other.markers["wrist"])
    ideal = run_simulation(small_config(seed=3, imu=ImuConfig(enabled=False)))
    np.testing.assert_array_equal(first.markers["wrist"], ideal.markers["wrist"])  # sensor noise draws apart


def test_signals_are_quantised_and_saturate() -> None:
    config = ImuConfig()
    device = sample_device(config, np.random.default_rng(0))
    huge = np.zeros((1, 4, 3))
    huge[0, :, 0] = [0.0, 100.0, -100.0, 1e-3]
    ideal = IdealSignals(gyro=huge * 1.0, accel=huge * 10.0, mag=np.zeros((1, 4, 3)))
    out = measure(ideal, device, np.zeros(1, dtype=int), config, 60.0, np.random.default_rng(1))
    gyro_range, accel_range = np.deg2rad(config.gyro_range_dps), config.accel_range_g * 9.80665
    assert out.gyro[0, 1, 0] == pytest.approx(gyro_range, rel=1e-4)
    assert out.gyro[0, 2, 0] == pytest.approx(-gyro_range, rel=1e-4)
    assert out.accel[0, 1, 0] == pytest.approx(accel_range, rel=1e-4)
    gyro_lsb = gyro_range / 2**15
    counts = out.gyro / gyro_lsb
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
    mag_counts = out.mag / config.mag_lsb_uT
    np.testing.assert_allclose(mag_counts, np.round(mag_counts), atol=1e-6)


def test_heldout_participants_appear_only_in_test_with_their_arm_lengths() -> None:
    config = small_config(heldout_participants=(PAPER_PARTICIPANTS["p2"], PAPER_PARTICIPANTS["p3"]))
    sim = run_simulation(config)
    people = config.participants + config.heldout_participants
    names = np.array([people[i].name for i in sim.episodes.participant])
    assert set(names[sim.episodes.split == "train"]) == {"p1"}
    assert set(names[sim.episodes.split == "test"]) == {"p1", "p2", "p3"}
    upper = np.linalg.norm(sim.arm.elbow - sim.arm.shoulder, axis=-1)[:, 0]
    for person in people:
        np.testing.assert_allclose(upper[names == person.name], person.upper_arm_m, atol=1e-9)


def test_right_arm_reaches_with_the_elbow_on_the_right() -> None:
    right = tuple(dataclasses.replace(p, arm="right") for p in small_config().participants)
    sim = run_simulation(small_config(participants=right))
    plan, arm = sim.plan, sim.arm
    assert np.all(plan.side == 1.0)
    torso_right = np.cross(plan.forward, [0.0, 0.0, 1.0])
    elbow_out = np.sum((arm.elbow[:, -1] - arm.shoulder[:, -1]) * torso_right, axis=1)
    assert np.median(elbow_out) > 0
    assert np.linalg.norm(arm.wrist[:, -1] - plan.target, axis=1).max() < 0.006


def test_device_seed_keeps_the_band_and_changes_the_reaches() -> None:
    first = run_simulation(small_config(seed=1, device_seed=7))
    second = run_simulation(small_config(seed=2, device_seed=7))
    own = run_simulation(small_config(seed=1))
    for band in first.device:
        assert first.device[band].to_dict() == second.device[band].to_dict()
        assert first.device[band].to_dict() != own.device[band].to_dict()
    assert not np.allclose(first.markers["wrist"], second.markers["wrist"])
    np.testing.assert_array_equal(first.markers["wrist"], own.markers["wrist"])  # only the band changed
