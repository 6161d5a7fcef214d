"""Recording, measured on a simulated session: how fast the guided session and the import run,
and how well the import lines the motion capture up with the band, against the simulator's truth.

The session: every cell three times (126 reaches, about 7.4 minutes at 60 Hz), the simulated band's
rest and hold around each reach, a Motive-like take at 120 Hz whose clock starts 2 s early and
runs 40 ppm fast, with occlusions. The alignment is compared, in this one run, with the
baseline that cross-correlates |w| with the forearm's swing rate without fitting the forearm's
axis (the ratio of their clock errors).

    python benchmarks/bench_record.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import tempfile
import time
from pathlib import Path

import numpy as np

from _report import write_section

from imureach.data.board import Board
from imureach.data.meta import Participant
from imureach.data.schema import MARKER_COLUMNS
from imureach.record.align import AlignConfig
from imureach.record.build import BuildConfig, build_dataset
from imureach.record.plan import PlanConfig, make_plan
from imureach.record.recording import RecordingHeader, RecordingWriter, read_recording
from imureach.record.session import GuidedSession, SessionConfig
from imureach.sim.mocap import MocapExportConfig
from imureach.sim.session import UNIX_MINUS_PERF_S, simulate_session


def record(folder: Path, prompts, session) -> float:
    header = RecordingHeader(participant=Participant("p1", 0.29, 0.285), protocol="framed", sample_rate_hz=60.0,
                             plan=tuple(prompts))
    config = SessionConfig(countdown_s=0.3, wait_for_enter=False)
    guided = GuidedSession(RecordingWriter(folder, header), prompts, config, out=io.StringIO(),
                           unix_minus_perf_s=UNIX_MINUS_PERF_S)
    started = time.perf_counter()
    summary = guided.run(iter(session.samples))
    elapsed = time.perf_counter() - started
    assert summary.recorded == len(prompts), summary
    return elapsed


def judge(folder: Path, session, align: AlignConfig) -> dict:
    started = time.perf_counter()
    dataset, report = build_dataset(read_recording(folder), [session.take], BuildConfig(align=align))
    elapsed = time.perf_counter() - started
    clock = report.clocks[0]
    from imureach.record.align import ClockFit

    fit = ClockFit(clock["unix_at_ref_s"], clock["ref_mocap_s"], 1.0 / (1.0 + clock["drift_ppm"] * 1e-6), 0.0, 0.0, 0)
    probe = np.linspace(session.take.time_s[0] + 3.0, session.take.time_s[-1], 400)
    clock_error = np.abs(fit.to_unix(probe) - session.true_unix(probe))
    starts = [w["start_counter"] for w in dataset.meta.source["windows"]]
    truth = np.stack([session.markers_m[s:s + 120] for s in starts])
    labels = dataset.frames(MARKER_COLUMNS)
    error = np.linalg.norm((labels - truth).reshape(len(starts), 120, 3, 3)[..., 2, :], axis=-1) * 1000
    return {"seconds": elapsed, "episodes": dataset.n_episodes, "rejected": len(report.rejected),
            "clock_max_ms": clock_error.max() * 1000, "clock_median_ms": np.median(clock_error) * 1000,
            "drift_ppm": clock["drift_ppm"], "wrist_median_mm": float(np.median(error)),
            "wrist_p99_mm": float(np.percentile(error, 99))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="reaches to each cell (default 3: 126 reaches)")
    args = parser.parse_args()
    prompts = make_plan(Board(), PlanConfig(repeats_per_cell=args.repeats, blocks=1, seed=0))
    with tempfile.TemporaryDirectory() as tmp:
        mocap = MocapExportConfig(path=Path(tmp) / "take.csv", drift_ppm=40.0)
        started = time.perf_counter()
        session = simulate_session([p.cell for p in prompts], mocap)
        simulate_s = time.perf_counter() - started
        duration_s = len(session.samples) / 60.0
        record_s = record(Path(tmp) / "rec", prompts, session)
        full = judge(Path(tmp) / "rec", session, AlignConfig())
        baseline = judge(Path(tmp) / "rec", session, dataclasses.replace(AlignConfig(), forearm_axis=False))
    rows = [f"| {name} | {r['clock_median_ms']:.2f} | {r['clock_max_ms']:.2f} | {r['drift_ppm']:+.1f} | "
            f"{r['wrist_median_mm']:.2f} | {r['wrist_p99_mm']:.2f} | {r['episodes']} ({r['rejected']} left out) | "
            f"{r['seconds']:.1f} |" for name, r in (("\\|w x u\\| with the fitted forearm axis (default)", full),
                                                     ("\\|w\\| only (baseline)", baseline))]
    header = ("| alignment | clock error median (ms) | max (ms) | drift found (ppm; true +40) "
              "| wrist label error median (mm) | p99 (mm) | episodes | import (s) |\n"
              "|---|---|---|---|---|---|---|---|")
    body = f"""A simulated session of {len(prompts)} reaches ({duration_s / 60:.1f} min at 60 Hz; the take's clock
40 ppm fast, occlusions on), recorded through `GuidedSession` and imported with `build_dataset`.

- Guided session: {len(session.samples)} samples in {record_s:.2f} s, {len(session.samples) / record_s:,.0f} samples/s
  ({len(session.samples) / record_s / 60:,.0f} times the band's rate), every episode flushed and synced as it ended.
- Simulating the session took {simulate_s:.1f} s (not part of recording).

{header}
{chr(10).join(rows)}

Clock error ratio, baseline / default: median {baseline['clock_median_ms'] / full['clock_median_ms']:.1f}x,
max {baseline['clock_max_ms'] / full['clock_max_ms']:.1f}x (measured in this run). The wrist label error is the
distance between the imported wrist marker and the simulator's at each sample (the simulator's
markers already carry the mocap's noise, so what remains is the clock's error and the 120 Hz -> 60 Hz
resampling).
"""
    write_section("record", "python benchmarks/bench_record.py", body)
    print(body)


if __name__ == "__main__":
    main()
