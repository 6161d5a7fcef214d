"""Helpers for the recording tests: a simulated session (see imureach.sim.session)."""

from __future__ import annotations

import io
from pathlib import Path

from imureach.data.meta import Participant
from imureach.record.plan import Prompt
from imureach.record.recording import RecordingHeader, RecordingWriter, read_recording
from imureach.record.session import GuidedSession, SessionConfig
from imureach.sim.band import DeviceConfig
from imureach.sim.mocap import MocapExportConfig
from imureach.sim.session import UNIX_MINUS_PERF_S, SimulatedSession
from imureach.sim.session import simulate_session as _simulate

RATE = 60.0
UNIX_MINUS_PERF = UNIX_MINUS_PERF_S
P1 = Participant("p1", 0.29, 0.285)
CELLS = ["A0", "C3", "G5", "D2", "B4", "F1"]  # the recorded session: two blocks of three
QUICK = SessionConfig(countdown_s=0.3, wait_for_enter=False)


def prompts_of(cells: list[str], per_block: int | None = None) -> list[Prompt]:
    per_block = per_block or len(cells)
    return [Prompt(i, i // per_block, c) for i, c in enumerate(cells)]


def header_of(prompts: list[Prompt], torso: bool = False) -> RecordingHeader:
    return RecordingHeader(participant=P1, protocol="framed", sample_rate_hz=RATE, plan=tuple(prompts), torso=torso)


def simulate_session(cells: list[str], tmp: Path, device: DeviceConfig = DeviceConfig(),
                     mocap: MocapExportConfig | None = None) -> SimulatedSession:
    return _simulate(cells, mocap or MocapExportConfig(path=tmp / "take.csv"), device)


def record(folder: Path, source, prompts=None, config: SessionConfig = QUICK, resume: bool = False,
           torso: bool = False):
    """Run a guided session of ``CELLS`` (or continue the one in ``folder``) on ``source``'s samples
    (``torso``: a new recording of the torso band too)."""
    header = read_recording(folder).header if resume else header_of(prompts_of(CELLS, per_block=3), torso)
    done = read_recording(folder).done_prompts() if resume else set()
    writer = RecordingWriter(folder, header, resume=resume)
    todo = [p for p in (prompts or header.plan) if p.number not in done]
    return GuidedSession(writer, todo, config, out=io.StringIO(), unix_minus_perf_s=UNIX_MINUS_PERF).run(source)
