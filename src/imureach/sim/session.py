"""A guided session with the simulated band, without waiting for real time: every sample the
device would send (as the host receives it) and the take motion capture would export of it.

The samples come from the same reaches the simulated device plays (`imureach device simulate`),
so a session run through ``GuidedSession`` and ``build_dataset`` here behaves as one recorded
through the pseudo-terminal, only faster: the tests and the recording benchmark use it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.record.mocap import MocapTake
from imureach.sim.band import DeviceConfig
from imureach.sim.mocap import MocapExportConfig, MocapRecorder
from imureach.sim.reaches import band_reaches, played_frames
from imureach.stream.sample import ImuSample

PERF_START_S = 5000.0  # the host's perf_counter at the first sample
UNIX_MINUS_PERF_S = 1.8e9  # the host's Unix clock minus its perf_counter


@dataclass
class SimulatedSession:
    samples: list[ImuSample]  # as received, perf_counter times from PERF_START_S at the device's rate (with
    # ``torso`` where the device wears the sternum band)
    markers_m: np.ndarray  # (N, 9) per sample: shoulder, elbow, wrist, m, board frame (the simulator's truth)
    take: MocapTake  # what motion capture exported, on its own clock
    truth: list[dict]  # per reach: cell, final wrist (m), index of the reach's first sample
    mocap: MocapExportConfig
    # (N, 4) w, x, y, z per sample: the sternum sensor's true rotation to the board (with the torso band)
    torso_quat: np.ndarray | None = None

    def true_unix(self, mocap_s: np.ndarray) -> np.ndarray:
        """(..) s: the Unix time at which the take's clock read ``mocap_s``."""
        return self.mocap.unix_time(mocap_s, PERF_START_S + UNIX_MINUS_PERF_S - self.mocap.lead_s)


def simulate_session(cells: list[str], mocap: MocapExportConfig, device: DeviceConfig = DeviceConfig()
                     ) -> SimulatedSession:
    """The band reaching to ``cells`` in order, resting ``device.rest_s`` before and holding
    ``device.hold_s`` after each reach, as the simulated device plays them (``device.torso``: with
    the sternum band's readings in each sample's ``torso``)."""
    rate = device.sample_rate_hz
    rest, hold = round(device.rest_s * rate), round(device.hold_s * rate)
    samples, markers, truth, rotations = [], [], [], []
    for n, reach in enumerate(band_reaches(device.seed, device.device_seed, tuple(cells), device.torso)):
        last = n + 1 == len(cells)
        truth.append({"cell": reach.target_cell, "final_wrist_m": reach.final_wrist_m, "first": len(samples) + rest})
        markers.append(played_frames(reach.markers_m, rest, hold, last))
        imu = played_frames(reach.imu, rest, hold, last)
        torso = played_frames(reach.torso, rest, hold, last) if device.torso else [None] * len(imu)
        if device.torso:
            rotations.append(played_frames(reach.torso_quat, rest, hold, last))
        for values, sternum in zip(imu, torso):
            k = len(samples)
            samples.append(ImuSample(values=values, received_s=PERF_START_S + k / rate, seq=k % 65536,
                                     device_time_s=k / rate, torso=sternum))
    markers = np.concatenate(markers)
    rotation = np.concatenate(rotations) if rotations else None  # the take tracks the band's rigid body
    take = MocapRecorder(mocap, PERF_START_S + UNIX_MINUS_PERF_S, 1.0 / rate).take(markers, rotation)
    return SimulatedSession(samples, markers, take, truth, mocap, rotation)
