"""The rendezvous study's reaches with the sternum band: the same reaches, and the torso beside them."""

from __future__ import annotations

import numpy as np

from imureach.sim.reaches import study_campaign, study_reaches


def test_a_torso_study_has_the_two_band_reaches_and_their_torso() -> None:
    two, three = study_reaches("p2", 6, seed=4), study_reaches("p2", 6, seed=4, torso=True)
    assert two.torso is None and three.torso.shape == (6, three.imu.shape[1], 9)
    assert three.torso.dtype == np.float32 and np.isfinite(three.torso).all()
    for field in ("imu", "wrist", "elbow", "shoulder", "motion_end_s", "cells"):
        np.testing.assert_array_equal(getattr(two, field), getattr(three, field))
    gravity = np.linalg.norm(three.torso[:, :, 3:6].mean(axis=1), axis=1)
    np.testing.assert_allclose(gravity, 9.81, atol=0.5)  # the sternum at rest and reaching: about 1 g


def test_dropping_reaches_keeps_the_torso_beside_its_reach() -> None:
    three = study_reaches("p1", 5, seed=2, session="handover", torso=True)
    rest = three.drop_first(2)
    np.testing.assert_array_equal(rest.torso, three.torso[2:])
    np.testing.assert_array_equal(rest.imu, three.imu[2:])
    assert study_reaches("p1", 3, seed=2).drop_first(1).torso is None


def test_a_two_band_study_campaign_is_configured_as_before() -> None:
    config = study_campaign("p3", 10, seed=1)
    assert not config.torso.enabled and study_campaign("p3", 10, seed=1, torso=True).torso.enabled
