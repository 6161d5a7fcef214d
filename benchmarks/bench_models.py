"""The models against the baselines on the default simulated dataset, in one run.

Trains the wrist MLP with and without the reverse curriculum, LSTM-Pos (positions only) on the
curriculum-trained wrist model, and the plain LSTM on raw features; evaluates them and every
baseline on the test split; times training (2 cores) and one prediction (1 core).

    python benchmarks/bench_models.py [--data DIR] [--seed 0]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch

from _report import write_section

from imureach.data.dataset import read_dataset, write_dataset
from imureach.eval.evaluate import evaluate_baselines, evaluate_checkpoint
from imureach.models.target import TargetModelConfig
from imureach.models.wrist import WristModelConfig
from imureach.sim.config import SimulatorConfig
from imureach.sim.simulator import simulate_dataset
from imureach.train.target import TargetTrainConfig, train_target
from imureach.train.wrist import WristTrainConfig, train_wrist


def timed(fn):
    start = time.perf_counter()
    result = fn()
    return result, time.perf_counter() - start


def latency_ms(model, example: torch.Tensor, repeats: int = 300) -> float:
    """Median time of one prediction on one core."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    with torch.no_grad():
        for _ in range(20):
            model.predict(example)
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            model.predict(example)
            times.append(time.perf_counter() - start)
    torch.set_num_threads(threads)
    return 1000.0 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--data", type=Path, help="dataset folder (default: simulate the default dataset)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.data or Path(tmp) / "ds"
        if args.data is None:
            write_dataset(simulate_dataset(SimulatorConfig()), path)
        dataset = read_dataset(path)
        wrist_cl, t_wrist_cl = timed(lambda: train_wrist(dataset, WristModelConfig(), WristTrainConfig(seed=args.seed)))
        direct = WristTrainConfig(seed=args.seed).without_curriculum()
        wrist_direct, t_wrist_direct = timed(lambda: train_wrist(dataset, WristModelConfig(), direct))
        target_config = TargetTrainConfig(seed=args.seed)
        lstm_pos, t_pos = timed(lambda: train_target(dataset, wrist_cl, TargetModelConfig(), target_config))
        lstm, t_lstm = timed(lambda: train_target(dataset, None, TargetModelConfig(input="raw"), target_config))
        rows = [
            (evaluate_checkpoint(wrist_cl, dataset, name="MLP, reverse curriculum"), t_wrist_cl, wrist_cl),
            (evaluate_checkpoint(wrist_direct, dataset, name="MLP, direct"), t_wrist_direct, wrist_direct),
            (evaluate_checkpoint(lstm_pos, dataset, name="LSTM-Pos (positions)"), t_pos, lstm_pos),
            (evaluate_checkpoint(lstm, dataset, name="LSTM (raw, all sensors)"), t_lstm, lstm),
        ]
        baselines = evaluate_baselines(dataset, wrist_cl)
    print_and_write(rows, baselines)


def print_and_write(rows, baselines) -> None:
    def of_kind(kind: str) -> list:
        return [r for r in rows if r[0].kind == kind] + [(b, None, None) for b in baselines if b.kind == kind]

    wrist_rows, target_rows = of_kind("wrist"), of_kind("target")
    body = ["Default simulated dataset (840 train / 336 test episodes), test split. Errors in mm: mean over all "
            "test frames (wrist) or windows (target), +/- std across test episodes.", "",
            "### Wrist position", "",
            "| model | error (mm) | curriculum | training (s) | one prediction (ms, 1 core) |",
            "|---|---:|---|---:|---:|"]
    for result, seconds, checkpoint in wrist_rows:
        latency = f"{latency_ms(checkpoint.model, torch.zeros(1, len(checkpoint.channels))):.3f}" if checkpoint else "-"
        body.append(f"| {result.name} | {result.summary.mean_mm:.1f} +/- {result.summary.std_mm:.1f} | "
                    f"{result.info.get('status') or '-'} | {seconds:.0f} | {latency} |" if seconds else
                    f"| {result.name} | {result.summary.mean_mm:.1f} +/- {result.summary.std_mm:.1f} | - | - | - |")
    body += ["", "### Target (final wrist position)", "",
             "| model | mean over the motion | t = 1.0 s | t = 2.0 s | parameters | training (s) "
             "| one prediction (ms, 1 core) |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for result, seconds, checkpoint in target_rows:
        s = result.summary
        cells = (f"| {result.name} | {s.mean_mm:.1f} +/- {s.std_mm:.1f} "
                 f"| {s.at_times_mm['1']:.1f} | {s.at_times_mm['2']:.1f} |")
        if checkpoint is None:
            body.append(cells + " - | - | - |")
            continue
        example = torch.zeros(1, checkpoint.model.config.window, int(checkpoint.model.input_mean.numel()))
        latency = latency_ms(checkpoint.model, example)
        body.append(cells + f" {checkpoint.parameter_count} | {seconds:.0f} | {latency:.2f} |")
    best_baseline = {t: min(b.summary.at_times_mm[t] for b in baselines if b.kind == "target") for t in ("1", "2")}
    best_mean = min(b.summary.mean_mm for b in baselines if b.kind == "target")
    pos = next(r[0] for r in rows if r[0].name.startswith("LSTM-Pos"))
    filter_fk = next(b for b in baselines if b.name == "filter_fk")
    mlp = rows[0][0]
    body += ["", "Goals:",
             f"- MLP below filter_fk: {mlp.summary.mean_mm:.1f} vs {filter_fk.summary.mean_mm:.1f} mm "
             f"(ratio {mlp.summary.mean_mm / filter_fk.summary.mean_mm:.2f}).",
             f"- LSTM-Pos below every baseline: mean {pos.summary.mean_mm:.1f} vs best baseline {best_mean:.1f} mm; "
             f"t = 1.0 s {pos.summary.at_times_mm['1']:.1f} vs {best_baseline['1']:.1f}; "
             f"t = 2.0 s {pos.summary.at_times_mm['2']:.1f} vs {best_baseline['2']:.1f}."]
    print("\n".join(body))
    write_section("models", "python benchmarks/bench_models.py", "\n".join(body))


if __name__ == "__main__":
    main()
