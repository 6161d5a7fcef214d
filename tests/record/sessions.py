"""Helpers for the recording tests: a simulated session (see imureach.record.simulated_session)."""

from __future__ import annotations

from pathlib import Path

from imureach.data.meta import Participant
from imureach.record.plan import Prompt
from imureach.record.recording import RecordingHeader
from imureach.record.simulated_mocap import MocapExportConfig
from imureach.record.simulated_session import UNIX_MINUS_PERF_S, SimulatedSession
from imureach.record.simulated_session import simulate_session as _simulate
from imureach.stream.device import DeviceConfig

RATE = 60.0
UNIX_MINUS_PERF = UNIX_MINUS_PERF_S
P1 = Participant("p1", 0.29, 0.285)


def prompts_of(cells: list[str], per_block: int | None = None) -> list[Prompt]:
    per_block = per_block or len(cells)
    return [Prompt(i, i // per_block, c) for i, c in enumerate(cells)]


def header_of(prompts: list[Prompt]) -> RecordingHeader:
    return RecordingHeader(participant=P1, protocol="framed", sample_rate_hz=RATE, plan=tuple(prompts))


def simulate_session(cells: list[str], tmp: Path, device: DeviceConfig = DeviceConfig(),
                     mocap: MocapExportConfig | None = None) -> SimulatedSession:
    return _simulate(cells, mocap or MocapExportConfig(path=tmp / "take.csv"), device)
