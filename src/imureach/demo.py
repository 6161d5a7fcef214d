"""``imureach demo``: every stage of the system, end to end, on embedded defaults."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

from imureach.data.dataset import read_dataset, write_dataset
from imureach.data.summary import summarize
from imureach.sim.config import SimulatorConfig
from imureach.sim.simulator import simulate_dataset
from imureach.viz.dataset_plots import plot_coverage, plot_episode


@dataclasses.dataclass
class DemoContext:
    out: Path
    seed: int
    results: list[str] = dataclasses.field(default_factory=list)  # lines for the final summary


def _simulate(ctx: DemoContext) -> None:
    path = ctx.out / "dataset"
    config = SimulatorConfig(seed=ctx.seed)
    write_dataset(simulate_dataset(config), path, overwrite=True)
    dataset = read_dataset(path)
    print("\n".join("    " + line for line in summarize(dataset, str(path))))
    ctx.results.append(f"dataset: {path} ({dataset.n_episodes} episodes)")


def _figures(ctx: DemoContext) -> None:
    dataset = read_dataset(ctx.out / "dataset")
    figures = [plot_coverage(dataset, ctx.out / "figures" / "coverage.png")]
    for episode in (0, 1, 2):
        figures.append(plot_episode(dataset, episode, ctx.out / "figures" / f"episode_{episode}.png"))
    ctx.results.append(f"figures: {', '.join(str(f) for f in figures)}")


STAGES: list[tuple[str, Callable[[DemoContext], None]]] = [
    ("simulate the paper's protocol (840 train / 336 test reaches)", _simulate),
    ("draw the dataset's figures", _figures),
]


def run_demo(out: Path, seed: int = 0) -> int:
    ctx = DemoContext(out=Path(out), seed=seed)
    ctx.out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    for number, (title, stage) in enumerate(STAGES, start=1):
        print(f"[{number}/{len(STAGES)}] {title} ...", flush=True)
        begun = time.perf_counter()
        stage(ctx)
        print(f"    done in {time.perf_counter() - begun:.1f} s", flush=True)
    print(f"\nimureach demo finished in {time.perf_counter() - started:.1f} s")
    for line in ctx.results:
        print(f"  {line}")
    return 0
