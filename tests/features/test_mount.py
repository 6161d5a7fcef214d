"""The donning's mount from the elbow's two axes: exact constructions, simulator truth, and a stream
that learns what the batch fit finds."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.features.device import fit_device, quiet_mask
from imureach.features.mount import (
    MIN_POSES,
    NOMINAL_FOREARM,
    NOMINAL_HINGE,
    Mount,
    MountStatistic,
    MountTracker,
    canonical,
    fit_mount,
    relative_rotations,
    session_frames,
)
from imureach.sim.config import SimulatorConfig
from imureach.sim.rotations import rot_x, rot_y, rot_z
from imureach.sim.simulator import run_simulation, to_dataset
from imureach.train.data import episode_arrays


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(abs(a @ b), -1.0, 1.0))))


def _elbow_poses(upper_mount: np.ndarray, wrist_mount: np.ndarray, n: int, rng) -> np.ndarray:
    """(n, 3, 3) the wrist band in the upper-arm band's frame: the elbow flexed about the hinge (z of
    the upper arm's segment frame), the forearm turned about its own axis (x), each band mounted."""
    flexion, pronation = rng.uniform(0.3, 2.2, n), rng.uniform(-0.5, 1.6, n)
    return np.einsum("ji,njk,nkl,lm->nim", upper_mount, rot_z(flexion), rot_x(pronation), wrist_mount)


NOMINAL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # the simulator's nominal mount


def test_a_known_mount_is_recovered_exactly_from_exact_poses():
    rng = np.random.default_rng(1)
    upper = rot_x(np.deg2rad(14.0)) @ rot_y(np.deg2rad(-4.0)) @ rot_z(np.deg2rad(2.5)) @ NOMINAL
    wrist = rot_x(np.deg2rad(-9.0)) @ rot_y(np.deg2rad(3.0)) @ rot_z(np.deg2rad(-3.5)) @ NOMINAL
    mount = fit_mount(_elbow_poses(upper, wrist, 4000, rng))
    # exact but for the prior's pull towards the nominal mount, which 4000 poses outweigh
    assert mount.fitted and mount.rms < 1e-3
    assert _angle_deg(mount.hinge, upper.T @ [0.0, 0.0, 1.0]) < 0.1
    assert _angle_deg(mount.forearm, wrist.T @ [1.0, 0.0, 0.0]) < 0.1
    to_upper, to_wrist = mount.rotations()
    for rotation in (to_upper, to_wrist):
        np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(to_upper @ mount.hinge, NOMINAL_HINGE, atol=1e-12)
    np.testing.assert_allclose(to_wrist @ mount.forearm, NOMINAL_FOREARM, atol=1e-12)


def test_the_statistic_adds_up_so_a_stream_fits_what_the_batch_fits():
    rng = np.random.default_rng(2)
    upper = rot_x(np.deg2rad(-10.0)) @ NOMINAL
    wrist = rot_y(np.deg2rad(4.0)) @ NOMINAL
    poses = _elbow_poses(upper, wrist, 300, rng)
    whole = MountStatistic().add(poses)
    halves = MountStatistic().add(poses[:100]).add(poses[100:])
    one_by_one = MountStatistic()
    for pose in poses:
        one_by_one.add(pose)
    for other in (halves, one_by_one):
        np.testing.assert_allclose(other.moments, whole.moments, atol=1e-10)
        assert other.poses == whole.poses == 300
    np.testing.assert_allclose(one_by_one.fit().hinge, whole.fit().hinge, atol=1e-9)


def test_few_poses_move_the_fit_little_from_the_nominal_mount():
    """The prior (the donning spread) holds a fit from one pose near the nominal mount; each new
    pose pulls it towards the truth."""
    rng = np.random.default_rng(4)
    upper = rot_x(np.deg2rad(10.0)) @ rot_y(np.deg2rad(3.0)) @ NOMINAL
    wrist = rot_y(np.deg2rad(-3.0)) @ rot_z(np.deg2rad(3.0)) @ NOMINAL
    truth = (upper.T @ [0.0, 0.0, 1.0], wrist.T @ [1.0, 0.0, 0.0])
    one_pose = np.repeat(_elbow_poses(upper, wrist, 1, rng), MIN_POSES, axis=0)
    errors = []
    for poses in (one_pose, _elbow_poses(upper, wrist, MIN_POSES, rng)):
        mount = fit_mount(poses)
        errors.append(max(_angle_deg(mount.hinge, truth[0]), _angle_deg(mount.forearm, truth[1])))
    nominal = max(_angle_deg(NOMINAL_HINGE, truth[0]), _angle_deg(NOMINAL_FOREARM, truth[1]))
    assert errors[0] < nominal + 0.5 and errors[1] < 0.3 * nominal


def test_too_few_or_disagreeing_poses_keep_the_nominal_mount():
    rng = np.random.default_rng(3)
    few = _elbow_poses(NOMINAL, NOMINAL, MIN_POSES - 1, rng)
    kept = fit_mount(few)
    assert not kept.fitted and kept.poses == 0
    np.testing.assert_array_equal(kept.hinge, NOMINAL_HINGE)
    np.testing.assert_array_equal(kept.forearm, NOMINAL_FOREARM)
    random = np.linalg.qr(rng.normal(size=(500, 3, 3)))[0]  # no elbow joins these: no mount satisfies them
    random *= np.sign(np.linalg.det(random))[:, None, None]
    assert not fit_mount(random).fitted


@pytest.fixture(scope="module")
def campaign():
    simulation = run_simulation(SimulatorConfig())
    dataset = to_dataset(simulation)
    return simulation, dataset, fit_device(dataset.imu("train"))


def _true_axes(simulation, episode: int) -> tuple[np.ndarray, np.ndarray]:
    return (simulation.mounts["upper_arm"].rotation[episode].T @ [0.0, 0.0, 1.0],
            simulation.mounts["wrist"].rotation[episode].T @ [1.0, 0.0, 0.0])


def test_each_simulated_donning_is_fitted_within_a_degree(campaign):
    """From the bands' raw readings alone (the device's errors fitted on the training split): every
    donning's axes within 1 deg of the simulator's, where the nominal mount is 2 to 17 deg off."""
    simulation, dataset, device = campaign
    episodes = dataset.episodes(None)
    _, mounts = session_frames(dataset.imu(None), episodes.session, device)
    fitted_error, nominal_error = [], []
    for session, mount in mounts.items():
        hinge, forearm = _true_axes(simulation, int(np.flatnonzero(episodes.session == session)[0]))
        fitted_error += [_angle_deg(mount.hinge, hinge), _angle_deg(mount.forearm, forearm)]
        nominal_error += [_angle_deg(NOMINAL_HINGE, hinge), _angle_deg(NOMINAL_FOREARM, forearm)]
    assert len(mounts) == 9 and max(fitted_error) < 1.0
    assert np.mean(fitted_error) < 0.15 * np.mean(nominal_error)


def test_canonical_frames_fit_to_the_nominal_mount(campaign):
    """Turned into the fitted mount's frames, a donning's readings fit the nominal mount: nothing is
    left to take out."""
    _, dataset, device = campaign
    test = episode_arrays(dataset, "test")
    mine = test.session == test.session[0]
    frames, _ = session_frames(test.imu[mine], None, device)
    quiet = quiet_mask(test.imu[mine])
    refit = fit_mount(relative_rotations(frames[quiet].astype(np.float64)))
    assert _angle_deg(refit.hinge, NOMINAL_HINGE) < 0.05 and _angle_deg(refit.forearm, NOMINAL_FOREARM) < 0.05
    nominal = canonical(device.correct(test.imu[mine][:2]), Mount())
    np.testing.assert_allclose(nominal, device.correct(test.imu[mine][:2]), atol=1e-12)


def test_a_tracker_learns_the_batch_fit_from_the_stream(campaign):
    _, dataset, device = campaign
    test = episode_arrays(dataset, "test")
    samples = test.imu[test.session == test.session[0]].reshape(-1, 18)
    tracker = MountTracker(device)
    for k, sample in enumerate(samples):
        tracker.observe(sample)
        if tracker.statistic.poses < MIN_POSES:
            assert not tracker.mount.fitted  # the nominal mount until there are enough poses
    batch = fit_mount(relative_rotations(device.correct(samples)[quiet_mask(samples)]))
    assert tracker.statistic.poses == batch.poses
    assert _angle_deg(tracker.mount.hinge, batch.hinge) < 0.1
    assert _angle_deg(tracker.mount.forearm, batch.forearm) < 0.1
    streamed = tracker.canonical(samples[-1])
    np.testing.assert_allclose(streamed, canonical(device.correct(samples[-1:]), tracker.mount)[0], rtol=1e-5,
                               atol=1e-5)
    fixed = MountTracker(device, fixed=batch)
    fixed.observe(samples[0])
    assert fixed.mount is batch and fixed.statistic.poses == 0


def test_a_refit_waits_for_settle_and_a_stream_that_never_settles_reads_the_same(campaign):
    """A refit never runs inside ``observe`` (it lands on no sample's latency): it waits for ``settle``
    (what a stream calls once its prediction is out), or for the next pose; either way the next
    sample is read by the same mount."""
    _, dataset, device = campaign
    test = episode_arrays(dataset, "test")
    samples = test.imu[test.session == test.session[0]].reshape(-1, 18)
    settled, unsettled = MountTracker(device), MountTracker(device)
    refits = 0
    for sample in samples:
        before = settled.mount
        settled.observe(sample)
        assert settled.mount is before  # observe only adds the pose
        read = settled.canonical(sample)
        refits += settled.settle()  # after the sample is read, as a stream does once it has published
        unsettled.observe(sample)
        np.testing.assert_array_equal(unsettled.canonical(sample), read)
    assert refits == (settled.statistic.poses - MIN_POSES) // settled.refit_every + 1
    assert not settled.settle()  # nothing due twice


def test_damaged_poses_never_give_a_fitted_mount():
    """NaN moments (a pose with NaN in it) fail every check: the nominal mount, not a NaN one."""
    statistic = MountStatistic()
    statistic.poses = MIN_POSES
    statistic.moments[:] = np.nan
    mount = statistic.checked(*_axes_of(Mount()))
    assert not mount.fitted and np.isfinite(mount.hinge).all() and np.isfinite(mount.forearm).all()


def _axes_of(mount: Mount):
    return mount.hinge, mount.forearm
