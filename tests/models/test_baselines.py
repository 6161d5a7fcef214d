"""The baselines: minimum jerk, nearest neighbour, mean target, and the filter + kinematics wrist."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.data.dataset import Dataset
from imureach.eval.metrics import errors_mm
from imureach.models.baselines import (
    TARGET_BASELINES,
    WRIST_BASELINES,
    FilterForwardKinematics,
    MeanTarget,
    MinimumJerk,
    NearestNeighbour,
)
from imureach.models.baselines.filter_fk import fit_sphere
from imureach.sim.reach import minimum_jerk
from imureach.train.data import episode_arrays

RATE, T = 60.0, 120
START = np.array([[0.10, -0.40, -0.20], [-0.05, -0.35, 0.00], [0.00, -0.45, 0.10]])
END = np.array([[0.25, -0.05, 0.15], [-0.30, -0.04, 0.20], [0.05, -0.06, -0.22]])


def minimum_jerk_reaches(model: MinimumJerk, onset_index: int, duration_index: int) -> tuple[np.ndarray, float]:
    """(E, T, 3) wrist paths that are exact minimum-jerk movements with (onset, duration) on the grid."""
    onset, duration = model.onsets_s[onset_index], model.durations_s[duration_index]
    s = minimum_jerk((np.arange(T) / RATE - onset) / duration)
    paths = START[:, None] + (END - START)[:, None] * s[None, :, None]
    return paths.astype(np.float32), onset + duration


def test_registries() -> None:
    assert TARGET_BASELINES == {"mean_target": MeanTarget, "min_jerk": MinimumJerk,
                                "nearest_neighbour": NearestNeighbour}
    assert WRIST_BASELINES == {"filter_fk": FilterForwardKinematics}


@pytest.mark.parametrize(("onset_index", "duration_index"), [(6, 5), (2, 9), (10, 3)])
def test_minimum_jerk_recovers_the_end_point(onset_index: int, duration_index: int) -> None:
    model = MinimumJerk(window=60, sample_rate_hz=RATE).fit(END)
    paths, end_s = minimum_jerk_reaches(model, onset_index, duration_index)
    predicted = model.predict(paths)
    assert predicted.shape == paths.shape
    assert np.isnan(predicted[:, :59]).all()
    assert np.isfinite(predicted[:, 59:]).all()
    ended = int(np.ceil(end_s * RATE))
    if ended < T:
        assert errors_mm(predicted[:, max(ended, 59):], END).max() < 1.0


def test_minimum_jerk_extrapolates_before_the_movement_ends() -> None:
    model = MinimumJerk(window=60, sample_rate_hz=RATE)
    paths, end_s = minimum_jerk_reaches(model, 6, 9)  # 0.3 s + 1.4 s: still moving at 1.1 s
    frame = 65
    assert frame / RATE < end_s
    assert errors_mm(paths[:, frame:frame + 1], END).min() > 50.0  # the hand is still far from the end point ...
    assert errors_mm(model.predict(paths)[:, frame:frame + 1], END).max() < 1.0  # ... which the profile predicts


def test_minimum_jerk_window_sets_the_first_prediction() -> None:
    model = MinimumJerk(window=30, sample_rate_hz=RATE)
    paths, _ = minimum_jerk_reaches(model, 6, 5)
    predicted = model.predict(paths, chunk=2)  # chunks smaller than the batch give the same answer
    assert np.isnan(predicted[:, :29]).all() and np.isfinite(predicted[:, 29:]).all()
    np.testing.assert_allclose(predicted, MinimumJerk(window=30).predict(paths), rtol=1e-6, equal_nan=True)


def test_nearest_neighbour_returns_the_identical_templates_target() -> None:
    rng = np.random.default_rng(0)
    templates = rng.normal(0.0, 0.2, (6, 40, 3)).astype(np.float32)
    targets = rng.normal(0.0, 0.3, (6, 3)).astype(np.float32)
    model = NearestNeighbour(window=10, k=1).fit(targets, templates)
    predicted = model.predict(templates[[4, 1, 4]])
    assert np.isnan(predicted[:, :9]).all()
    np.testing.assert_array_equal(predicted[:, 9:], np.broadcast_to(targets[[4, 1, 4]][:, None], (3, 31, 3)))


def test_nearest_neighbour_averages_the_k_closest() -> None:
    base = np.zeros((1, 20, 3), dtype=np.float32)
    templates = base + np.array([0.0, 0.01, 0.02, 0.5, 0.6], dtype=np.float32)[:, None, None]
    targets = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [9, 9, 9], [9, 9, 9]], dtype=np.float32)
    predicted = NearestNeighbour(window=5, k=3).fit(targets, templates).predict(base)
    np.testing.assert_allclose(predicted[0, 4:], np.full((16, 3), 1.0 / 3.0), rtol=1e-6)


def test_nearest_neighbour_needs_training_estimates() -> None:
    with pytest.raises(ValueError, match="nearest_neighbour needs the training episodes' wrist estimates"):
        NearestNeighbour().fit(np.zeros((3, 3)))


def test_mean_target_predicts_the_training_mean() -> None:
    rng = np.random.default_rng(1)
    final = rng.normal(0.0, 0.2, (50, 3))
    model = MeanTarget(window=60).fit(final)
    predicted = model.predict(np.zeros((4, 120, 3), dtype=np.float32))
    assert predicted.shape == (4, 120, 3)
    assert np.isnan(predicted[:, :59]).all()
    np.testing.assert_allclose(predicted[:, 59:], np.broadcast_to(final.mean(axis=0), (4, 61, 3)), rtol=1e-6)


def test_fit_sphere_recovers_a_known_centre() -> None:
    rng = np.random.default_rng(2)
    centre, radius = np.array([12.0, -30.0, 7.5]), 48.0
    directions = rng.normal(size=(300, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    np.testing.assert_allclose(fit_sphere(centre + radius * directions), centre, atol=1e-8)
    cap = directions[directions[:, 2] > 0.3]  # only part of the sphere, with noise
    noisy = centre + radius * cap + rng.normal(0.0, 0.2, (len(cap), 3))
    np.testing.assert_allclose(fit_sphere(noisy), centre, atol=1.0)


MARKERS = ("shoulder", "elbow", "wrist")


def markers_of(dataset: Dataset, split: str) -> dict[str, np.ndarray]:
    return {m: dataset.frames((f"{m}_x", f"{m}_y", f"{m}_z"), split) for m in MARKERS}


@pytest.fixture(scope="module")
def filter_fk(small_dataset: Dataset) -> FilterForwardKinematics:
    return FilterForwardKinematics().fit(episode_arrays(small_dataset, "train").imu, small_dataset.meta)


@pytest.fixture(scope="module")
def filter_fk_test(small_dataset: Dataset, filter_fk: FilterForwardKinematics):
    test = episode_arrays(small_dataset, "test")
    markers = markers_of(small_dataset, "test")
    return test, markers, filter_fk.predict(test.imu, markers, test.session, test.participant)


def test_filter_fk_estimates_the_wrist(filter_fk_test) -> None:
    test, _, estimates = filter_fk_test
    assert estimates.shape == test.wrist.shape and estimates.dtype == np.float32
    assert errors_mm(estimates, test.wrist).mean() < 250.0


def test_filter_fk_reads_markers_of_each_sessions_first_episode_only(small_dataset: Dataset,
                                                                     filter_fk: FilterForwardKinematics) -> None:
    train = episode_arrays(small_dataset, "train")
    sessions = np.unique(train.session)
    assert len(sessions) == 2
    chosen = np.concatenate([np.flatnonzero(train.session == s)[:3] for s in sessions])  # 3 episodes a session
    part = train.subset(chosen)
    markers = {m: v[chosen] for m, v in markers_of(small_dataset, "train").items()}
    baseline = filter_fk.predict(part.imu, markers, part.session, part.participant)
    firsts = [np.flatnonzero(part.session == s)[0] for s in sessions]
    others = np.setdiff1d(np.arange(len(part)), firsts)
    rng = np.random.default_rng(3)
    perturbed = {m: v.copy() for m, v in markers.items()}
    for m in MARKERS:
        perturbed[m][others] += rng.normal(0.0, 0.3, perturbed[m][others].shape)
    np.testing.assert_array_equal(filter_fk.predict(part.imu, perturbed, part.session, part.participant), baseline)
    # the calibration episodes' markers do matter: moving them there moves every estimate of that session
    moved = {m: v.copy() for m, v in markers.items()}
    for m in MARKERS:
        moved[m][firsts[1]] += np.array([0.05, 0.0, 0.0])  # a pure shift: same segment axes, shoulder 5 cm right
    shifted = filter_fk.predict(part.imu, moved, part.session, part.participant)
    second = part.session == sessions[1]
    np.testing.assert_array_equal(shifted[~second], baseline[~second])
    np.testing.assert_allclose(shifted[second] - baseline[second], np.broadcast_to([0.05, 0, 0], shifted[second].shape),
                               atol=1e-5)


def test_filter_fk_hard_iron_from_training_data(small_dataset: Dataset, filter_fk: FilterForwardKinematics) -> None:
    assert set(filter_fk.hard_iron_) == {"upper_arm", "wrist"}
    assert filter_fk.sample_rate_hz_ == small_dataset.meta.sample_rate_hz
    np.testing.assert_allclose(filter_fk.board_from_earth_ @ filter_fk.board_from_earth_.T, np.eye(3), atol=1e-12)
