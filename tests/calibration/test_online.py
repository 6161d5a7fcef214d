"""Online self-calibration: the correction follows the person's stance from hand-over to hand-over,
an outlier beyond the gate changes nothing, and one inside it lasts only until the next contact."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.calibration.online import OnlineConfig, StanceTracker
from imureach.errors import InputError

PRIOR = np.array([0.0, -0.35, 0.15])  # m, a training mean shoulder
STANCE_A = PRIOR + [0.05, 0.02, -0.04]
STANCE_B = PRIOR + [-0.08, -0.05, 0.03]  # 14 cm from A: a move


def _contacts(centre: np.ndarray, n: int, seed: int) -> np.ndarray:
    return centre + np.random.default_rng(seed).normal(0.0, 0.02, (n, 3))  # one contact's scatter


def test_the_correction_is_the_mean_of_the_contacts_since_the_last_move() -> None:
    tracker = StanceTracker(PRIOR)
    assert tracker.value_m is None
    first = _contacts(STANCE_A, 4, seed=1)
    for contact in first:
        assert tracker.add(contact).accepted
    assert np.allclose(tracker.value_m, first.mean(axis=0))
    moved = _contacts(STANCE_B, 3, seed=2)
    updates = [tracker.add(contact) for contact in moved]
    assert [u.new_stance for u in updates] == [True, False, False]
    assert np.allclose(tracker.value_m, moved.mean(axis=0))
    assert (tracker.accepted, tracker.rejected, tracker.stances) == (7, 0, 2)


def test_a_contact_beyond_the_gate_changes_nothing() -> None:
    tracker = StanceTracker(PRIOR)
    for contact in _contacts(STANCE_A, 3, seed=3):
        tracker.add(contact)
    before = tracker.value_m.copy()
    update = tracker.add(PRIOR + [0.5, 0.0, 0.0])  # the robot touched the table, 50 cm off
    assert not update.accepted and np.array_equal(tracker.value_m, before) and tracker.rejected == 1


def test_an_outlier_inside_the_gate_is_bounded_and_undone_by_the_next_good_contact() -> None:
    config = OnlineConfig()
    tracker = StanceTracker(PRIOR, config)
    good = _contacts(STANCE_A, 4, seed=4)
    for contact in good[:3]:
        tracker.add(contact)
    tracker.add(PRIOR + [0.0, 0.0, 0.29])  # a bad label, just inside the gate
    assert np.linalg.norm(tracker.value_m - PRIOR) <= config.gate_m  # the bound: never farther than the gate
    tracker.add(good[3])  # the person is where they were: a new "stance" of that one good contact
    assert np.linalg.norm(tracker.value_m - STANCE_A) < 0.05


def test_a_profile_seeds_the_tracker_and_bad_settings_are_refused() -> None:
    tracker = StanceTracker(PRIOR, value_m=STANCE_A)
    update = tracker.add(STANCE_A + [0.01, 0.0, 0.0])
    assert not update.new_stance and np.allclose(tracker.value_m, STANCE_A + [0.005, 0.0, 0.0])
    with pytest.raises(InputError, match="need 0 < new_stance_m < gate_m"):
        OnlineConfig(gate_m=0.05, new_stance_m=0.09)
    with pytest.raises(InputError, match=r"implied_m must be three finite numbers"):
        tracker.add([0.0, float("inf"), 0.0])


def _stance_contacts(rng: np.random.Generator, shoulder: np.ndarray, scale: float, n: int
                     ) -> list[tuple[np.ndarray, np.ndarray]]:
    """(wrist, the model's arm vector at scale 1) of ``n`` hand-overs in one stance."""
    arms = rng.normal([0.0, 0.45, -0.05], 0.12, (n, 3))  # m, reaches across the board
    return [(shoulder + scale * arm + rng.normal(0.0, 0.01, 3), arm) for arm in arms]


def test_the_hand_overs_within_each_stance_fit_the_arm_scale() -> None:
    rng = np.random.default_rng(7)
    config = OnlineConfig(learn_scale=True)
    tracker = StanceTracker(PRIOR, config, scale=1.0)
    for offset in ([0.0, 0.0, 0.0], [0.15, -0.05, 0.02], [-0.12, 0.04, -0.10], [0.05, 0.10, 0.0]):
        shoulder = PRIOR + offset
        for wrist, arm in _stance_contacts(rng, shoulder, 1.15, 8):
            tracker.add(wrist, arm)
    # the last stance's shoulder, at the scale the four stances fitted (the first is off by the
    # scale's error times the arm's mean, 0.45 m, which no stance can tell from the shoulder)
    assert np.linalg.norm(tracker.value_m - shoulder) < 0.02
    assert abs(tracker.scale - 1.15) < 0.02 and tracker.accepted == 32


def test_the_arm_scale_stays_at_its_prior_until_a_stance_has_two_hand_overs_and_without_learn_scale() -> None:
    rng = np.random.default_rng(8)
    first = _stance_contacts(rng, PRIOR, 1.3, 1)[0]
    learning = StanceTracker(PRIOR, OnlineConfig(learn_scale=True), scale=1.1)
    learning.add(*first)
    assert learning.scale == 1.1  # one hand-over: no difference to fit
    assert np.allclose(learning.value_m, first[0] - 1.1 * first[1])
    fixed = StanceTracker(PRIOR, OnlineConfig(learn_scale=False), scale=1.1)
    for wrist, arm in [first] + _stance_contacts(rng, PRIOR, 1.3, 6):
        fixed.add(wrist, arm)
    assert fixed.scale == 1.1
    with pytest.raises(InputError, match="need scale_prior_sd > 0 and contact_sd_m > 0"):
        OnlineConfig(scale_prior_sd=0.0)
