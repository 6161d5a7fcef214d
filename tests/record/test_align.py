"""Clock alignment recovers the mocap clock's offset and drift from the motion alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imureach.record.align import (
    AlignConfig,
    coarse_offset,
    fit_clock,
    forearm_axis,
    gyro_activity,
    mocap_activity,
    wrist_gyro,
)
from imureach.sim.band import DeviceConfig
from imureach.sim.mocap import MocapExportConfig
from tests.record.sessions import UNIX_MINUS_PERF, simulate_session

CELLS = ["A0", "B1", "C2", "D3", "E4", "F5", "G0", "A5", "B4", "C3", "D2", "E1", "F0", "G5",
         "A2", "B3", "C4", "D5", "E0", "F1", "G2", "A3", "B2", "C1", "D0", "E5", "F4", "G3", "A4", "B5"]


@pytest.fixture(scope="module")
def long_session(tmp_path_factory):
    """30 reaches, 105 s: long enough for a 60 ppm drift to move the clock by 6 ms."""
    mocap = MocapExportConfig(path=tmp_path_factory.mktemp("take") / "take.csv", drift_ppm=60.0, lead_s=7.3)
    return simulate_session(CELLS, tmp_path_factory.mktemp("session"), mocap=mocap)


def imu_of(session) -> tuple[np.ndarray, np.ndarray]:
    """(N,) Unix times and (N, 3) wrist gyro rates of the session's samples."""
    unix = np.array([s.received_s for s in session.samples]) + UNIX_MINUS_PERF
    return unix, wrist_gyro(np.array([s.values for s in session.samples]))


def test_offset_and_drift_are_recovered(long_session) -> None:
    unix, gyro = imu_of(long_session)
    take = long_session.take
    windows = [(unix[t["first"]], unix[t["first"]] + 2.0) for t in long_session.truth]
    clock = fit_clock(unix, gyro, take.time_s, take.markers["elbow"], take.markers["wrist"], windows, AlignConfig())
    probe = np.linspace(take.time_s[0] + 8, take.time_s[-1], 50)
    error = clock.to_unix(probe) - long_session.true_unix(probe)
    assert np.abs(error).max() < 0.003  # 3 ms, a sixth of a sample
    assert clock.drift_ppm == pytest.approx(60.0, abs=20.0)
    assert clock.episodes_used >= 25 and clock.correlation > 0.95
    np.testing.assert_allclose(clock.to_mocap(clock.to_unix(probe)), probe, atol=1e-9)


def test_the_forearm_axis_is_found_in_the_sensor_frame(long_session) -> None:
    # the simulated band has its x axis along the forearm, tilted by a few degrees at donning
    unix, gyro = imu_of(long_session)
    take = long_session.take
    swing = mocap_activity(take.time_s, take.markers["elbow"], take.markers["wrist"], 0.25)
    axis = forearm_axis(gyro, np.interp(unix, long_session.true_unix(take.time_s), swing))
    assert abs(axis[0]) > np.cos(np.radians(10.0))
    # with it, |w x u| from the gyroscope is the markers' swing rate, sample by sample
    at_samples = np.interp(unix, long_session.true_unix(take.time_s), swing)
    moving = at_samples > 1.0
    ratio = gyro_activity(gyro, axis)[moving] / at_samples[moving]
    assert np.median(np.abs(ratio - 1.0)) < 0.05


def test_the_coarse_search_needs_no_start_time(long_session) -> None:
    # the take's clock may be anywhere: the whole overlap is searched
    unix, gyro = imu_of(long_session)
    take = long_session.take
    swing = mocap_activity(take.time_s, take.markers["elbow"], take.markers["wrist"], 0.25)
    offset, _ = coarse_offset(unix, gyro_activity(gyro), take.time_s + 1234.5, swing, AlignConfig())
    assert offset == pytest.approx(long_session.true_unix(0.0) - 1234.5, abs=0.02)


def test_an_unrelated_take_is_refused(long_session, tmp_path: Path) -> None:
    unix, gyro = imu_of(long_session)
    other = simulate_session(CELLS[:8], tmp_path, device=DeviceConfig(seed=77, rest_s=2.3),
                             mocap=MocapExportConfig(path=tmp_path / "t.csv", seed=5))
    take = other.take
    with pytest.raises(ValueError, match=r"cannot line up the motion capture with the IMU: the forearm's motion "
                                         r"correlates only 0\.\d\d at best \(needs 0.5\)"):
        fit_clock(unix, gyro, take.time_s, take.markers["elbow"], take.markers["wrist"], [], AlignConfig())


def test_a_take_covering_part_of_the_session_lines_up_with_that_part(long_session) -> None:
    # the second of two takes: only the last third of the session, occlusions and all
    unix, gyro = imu_of(long_session)
    take = long_session.take
    late = take.time_s >= take.time_s[0] + 0.66 * (take.time_s[-1] - take.time_s[0])
    part = {m: p[late] for m, p in take.markers.items()}
    windows = [(unix[t["first"]], unix[t["first"]] + 2.0) for t in long_session.truth]
    clock = fit_clock(unix, gyro, take.time_s[late], part["elbow"], part["wrist"], windows, AlignConfig())
    probe = take.time_s[late][::100]
    assert np.abs(clock.to_unix(probe) - long_session.true_unix(probe)).max() < 0.003
