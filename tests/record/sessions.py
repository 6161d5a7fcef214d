"""A simulated guided session without waiting for real time: the device's samples, and what motion
capture saw of them, built from the same pieces the simulated device plays."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from imureach.data.meta import Participant
from imureach.record.mocap import MocapTake
from imureach.record.plan import Prompt
from imureach.record.recording import RecordingHeader
from imureach.record.simulated_mocap import MocapExportConfig, MocapRecorder
from imureach.stream.device import DeviceConfig, played_frames, simulated_reaches
from imureach.stream.sample import ImuSample

RATE = 60.0
PERF_START = 5000.0  # the host's perf_counter at the first sample
UNIX_MINUS_PERF = 1.8e9  # the host's Unix clock minus its perf_counter
P1 = Participant("p1", 0.29, 0.285)


@dataclass
class SimulatedSession:
    samples: list[ImuSample]
    markers_m: np.ndarray  # (N, 9) per sample: shoulder, elbow, wrist, m, board frame (the simulator's)
    take: MocapTake
    truth: list[dict]  # per reach: cell, final wrist (m), first sample of the reach
    mocap: MocapExportConfig

    def true_unix(self, mocap_s: np.ndarray) -> np.ndarray:
        """The Unix time at which the take's clock read ``mocap_s``."""
        start = PERF_START + UNIX_MINUS_PERF - self.mocap.lead_s
        return start + np.asarray(mocap_s) / (1.0 + self.mocap.drift_ppm * 1e-6)


def prompts_of(cells: list[str], per_block: int | None = None) -> list[Prompt]:
    per_block = per_block or len(cells)
    return [Prompt(i, i // per_block, c) for i, c in enumerate(cells)]


def header_of(prompts: list[Prompt]) -> RecordingHeader:
    return RecordingHeader(participant=P1, protocol="framed", sample_rate_hz=RATE, plan=tuple(prompts))


def simulate_session(cells: list[str], tmp: Path, device: DeviceConfig = DeviceConfig(),
                     mocap: MocapExportConfig | None = None) -> SimulatedSession:
    rest, hold = round(device.rest_s * RATE), round(device.hold_s * RATE)
    mocap = mocap or MocapExportConfig(path=tmp / "take.csv")
    samples, markers, truth = [], [], []
    for n, reach in enumerate(simulated_reaches(device.seed, device.device_seed, tuple(cells))):
        after = hold + (rest if n + 1 == len(cells) else 0)
        truth.append({"cell": reach.target_cell, "final_wrist_m": reach.final_wrist_m, "first": len(samples) + rest})
        markers.append(played_frames(reach.markers_m, rest, after))
        for values in played_frames(reach.imu, rest, after):
            k = len(samples)
            samples.append(ImuSample(values=values, received_s=PERF_START + k / RATE, seq=k % 65536,
                                     device_time_s=k / RATE))
    recorder = MocapRecorder(mocap, PERF_START + UNIX_MINUS_PERF, 1.0 / RATE)
    markers = np.concatenate(markers)
    return SimulatedSession(samples, markers, recorder.take(markers), truth, mocap)


def without_occlusions(mocap: MocapExportConfig) -> MocapExportConfig:
    return replace(mocap, occlusions_per_s=0.0)
