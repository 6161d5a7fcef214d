"""The sample that travels the streaming path: one IMU reading of both bands, as decoded."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.data.schema import IMU_CHANNELS, TORSO_CHANNELS

N_VALUES = len(IMU_CHANNELS)  # 18
N_TORSO_VALUES = len(TORSO_CHANNELS)  # 9


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One reading of both IMUs.

    ``values`` is (18,) float32 in ``IMU_CHANNELS`` order and the dataset's units (rad/s, m/s^2,
    uT); NaN where the device sent nothing. ``received_s`` is the host's ``time.perf_counter()``
    when the sample's last byte was read. ``seq`` and ``device_time_s`` are the device's own
    sequence number and clock where the protocol carries them (None otherwise). ``lost_before``
    counts samples known to be missing just before this one (a sequence jump, or the bytes a
    decoder skipped to find its place again). ``torso`` is the third band's (9,) float32 reading in
    ``TORSO_CHANNELS`` order where the device has one (NaN where this sample lacks it), else None.
    """

    values: np.ndarray
    received_s: float
    seq: int | None = None
    device_time_s: float | None = None
    lost_before: int = 0
    torso: np.ndarray | None = None
