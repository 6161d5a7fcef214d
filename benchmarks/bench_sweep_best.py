"""The best wrist model in the error budget's difficulty sweep, beside the paper's MLP.

Trains the armvec model as the best wrist model trains (imureach.train.default_models:
in the mount's frames, every-epoch selection) on each campaign of the sweep in
bench_wrist_budget.py (stance spread x 0, 0.5, 1, 1.5), from the same seeds and epochs as the
budget's saved run (benchmarks/results/wrist-budget.json), and rewrites that section with the new
column: its wrist error with its own shoulder estimate, and its arm-vector error.

    python benchmarks/bench_sweep_best.py [--print-only]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import RESULTS, write_section  # noqa: E402
from bench_wrist_budget import SWEEP_SCALES, interval, report, sweep_conditions  # noqa: E402

from imureach.eval.evaluate import evaluate_checkpoint  # noqa: E402
from imureach.sim.config import SimulatorConfig  # noqa: E402
from imureach.sim.simulator import simulate_dataset  # noqa: E402
from imureach.train.default_models import train_wrist_kind  # noqa: E402
from imureach.train.wrist import WristTrainConfig  # noqa: E402

BUDGET = RESULTS / "wrist-budget.json"


def measure_best(seeds: list[int], epochs: int) -> dict:
    """{scale: wrist and arm-vector errors (mm) with intervals, and the runs} of the best model."""
    sweep = {}
    for scale, condition in zip(SWEEP_SCALES, sweep_conditions(SimulatorConfig())):
        dataset = simulate_dataset(condition.config)
        runs = []
        for seed in seeds:
            started = time.perf_counter()
            checkpoint = train_wrist_kind(dataset, "armvec", WristTrainConfig(seed=seed, epochs=epochs), progress=False)
            result = evaluate_checkpoint(checkpoint, dataset)
            runs.append({"seed": seed, "wrist_mm": result.summary.mean_mm,
                         "arm_vector_mm": result.info["arm_vector_mm"], "status": checkpoint.metrics["status"],
                         "train_seconds": time.perf_counter() - started})
            print(f"x {scale:g} seed {seed}: wrist {runs[-1]['wrist_mm']:.1f}, arm {runs[-1]['arm_vector_mm']:.1f} mm "
                  f"({runs[-1]['train_seconds']:.0f} s)", flush=True)
        sweep[f"{scale:g}"] = {"runs": runs, "wrist_mm": interval([r["wrist_mm"] for r in runs]),
                               "arm_vector_mm": interval([r["arm_vector_mm"] for r in runs])}
    return sweep


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--print-only", action="store_true", help="print the section; write nothing")
    args = parser.parse_args()
    record = json.loads(BUDGET.read_text())
    results = record["results"]
    started = time.perf_counter()
    results["sweep_best"] = measure_best(results["seeds"], results["epochs"])
    results["sweep_best_seconds"] = time.perf_counter() - started
    body = report(results)
    print(body)
    if not args.print_only:
        command = record["command"].split(";")[0] + "; python benchmarks/bench_sweep_best.py"
        write_section("wrist-budget", command, body, results)


if __name__ == "__main__":
    main()
