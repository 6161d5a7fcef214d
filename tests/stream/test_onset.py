"""The onset detector on readings that are no numbers: a window holding one is not still, so no
rest offset is learnt from it and no motion is read into the samples after it."""

from __future__ import annotations

import numpy as np

from imureach.data.schema import IMU_CHANNELS
from imureach.stream.onset import WRIST_GYRO, OnsetConfig, OnsetDetector


def test_a_reading_that_is_no_number_is_no_rest_and_starts_no_motion() -> None:
    still = np.zeros(len(IMU_CHANNELS), np.float32)
    still[WRIST_GYRO] = [0.02, -0.01, 0.03]  # a resting offset
    broken = still.copy()
    broken[WRIST_GYRO[1]] = np.nan
    detector = OnsetDetector(OnsetConfig(), 60.0)
    window = detector._window
    outcomes = [detector.update(v) for v in [broken] + [still] * (window - 1)]
    assert detector._offset_rad_s is None and not detector._still_now()  # the window holds the NaN
    outcomes += [detector.update(still) for _ in range(3)]
    assert outcomes == [None] * (window + 3) and not detector.moving
    np.testing.assert_allclose(detector._offset_rad_s, still[WRIST_GYRO], rtol=1e-12)  # learnt once the NaN is gone
    turning = still.copy()
    turning[WRIST_GYRO[0]] += 1.0  # 1 rad/s: a motion, confirmed on its third sample
    assert [detector.update(turning) for _ in range(3)] == [None, None, 2] and detector.moving
