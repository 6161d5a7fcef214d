"""Simulate, write and read the default dataset (840 / 336 episodes); median of several runs.

The simulator goal is under 10 s on 2 cores. The table also gives each stage as a ratio to
reading the same dataset back, measured in the same run, so figures from different (noisy,
shared) machines can be compared.

    python benchmarks/bench_dataset.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from _report import write_section

from imureach.data.dataset import read_dataset, write_dataset
from imureach.sim.config import SimulatorConfig
from imureach.sim.simulator import simulate_dataset


def timed(fn, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    config = SimulatorConfig()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ds"
        simulate_s, dataset = timed(lambda: simulate_dataset(config), args.repeats)
        write_s, _ = timed(lambda: write_dataset(dataset, path, overwrite=True), args.repeats)
        read_s, read_back = timed(lambda: read_dataset(path), args.repeats)
        size_mb = (path / "episodes.parquet").stat().st_size / 1e6
    rows = [("simulate (vectorised over all episodes)", simulate_s), ("write (atomic, zstd Parquet)", write_s),
            ("read + validate + hash check", read_s)]
    body = [
        f"Default dataset: {read_back.n_episodes} episodes x {read_back.meta.episode_length} frames "
        f"({read_back.table.num_rows} rows, {size_mb:.1f} MB Parquet); median of {args.repeats} runs.",
        "",
        "| stage | seconds | ratio to read |",
        "|---|---:|---:|",
        *(f"| {name} | {seconds:.2f} | {seconds / read_s:.1f} |" for name, seconds in rows),
        "",
        f"Goal: simulate in under 10 s on 2 cores: {'met' if simulate_s < 10 else 'NOT met'} ({simulate_s:.1f} s).",
    ]
    print("\n".join(body))
    write_section("dataset", "python benchmarks/bench_dataset.py", "\n".join(body))


if __name__ == "__main__":
    main()
