"""The session plan: which cell to reach next (the paper's protocol: every cell, several times,
in random order, with the bands taken off and put on again between blocks)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from imureach.data.board import Board
from imureach.errors import InputError
from imureach.textfile import read_json


@dataclass(frozen=True)
class PlanConfig:
    repeats_per_cell: int = 2  # reaches to each cell in every block
    blocks: int = 1  # donning sessions; the bands are re-donned between blocks
    seed: int = 0
    cells: tuple[str, ...] | None = None  # None: every cell of the board (a pilot may use a few)

    def __post_init__(self) -> None:
        if self.repeats_per_cell < 1 or self.blocks < 1:
            raise InputError(f"plan: repeats_per_cell and blocks must be at least 1, got "
                             f"{self.repeats_per_cell} and {self.blocks}")


@dataclass(frozen=True)
class Prompt:
    number: int  # 0-based position in the session
    block: int
    cell: str


def make_plan(board: Board, config: PlanConfig) -> list[Prompt]:
    """Every cell ``repeats_per_cell`` times per block, shuffled within each block."""
    rng = np.random.default_rng(config.seed)
    for cell in config.cells or ():
        board.cell_index(cell)  # refuses a cell that is not on the board, naming it
    cells = list(config.cells or board.cell_names()) * config.repeats_per_cell
    prompts: list[Prompt] = []
    for block in range(config.blocks):
        for index in rng.permutation(len(cells)):
            prompts.append(Prompt(len(prompts), block, cells[index]))
    return prompts


def plan_to_json(prompts: list[Prompt]) -> list[dict]:
    return [asdict(p) for p in prompts]


def plan_from_json(items: list, where: str, board: Board = Board()) -> list[Prompt]:
    try:
        prompts = [Prompt(int(p["number"]), int(p["block"]), str(p["cell"])) for p in items]
    except (TypeError, KeyError, ValueError):
        raise InputError(f"{where}: plan entries must be objects with number, block and cell, e.g. "
                         '{"number": 0, "block": 0, "cell": "C3"}') from None
    if [p.number for p in prompts] != list(range(len(prompts))):
        raise InputError(f"{where}: plan numbers must run 0, 1, 2, ... in order")
    if any(b.block < a.block for a, b in zip(prompts, prompts[1:])) or (prompts and prompts[0].block < 0):
        raise InputError(f"{where}: plan blocks must start at 0 or more and never decrease")
    for prompt in prompts:
        try:
            board.cell_index(prompt.cell)
        except ValueError as error:
            raise InputError(f"{where}: prompt {prompt.number}: {error}") from None
    return prompts


def write_plan(prompts: list[Prompt], path: Path) -> None:
    path.write_text(json.dumps({"plan": plan_to_json(prompts)}, indent=1) + "\n")


def read_plan(path: Path) -> list[Prompt]:
    try:
        data = read_json(path, "write one with `imureach record --out DIR --write-plan`")
    except FileNotFoundError:
        raise FileNotFoundError(f"plan file {path} not found "
                                "(write one with `imureach record --out DIR --write-plan`)") from None
    items = data.get("plan") if isinstance(data, dict) else None
    if not isinstance(items, list) or not items:
        raise InputError(f'{path}: expected {{"plan": [{{"number": 0, "block": 0, "cell": "C3"}}, ...]}}')
    return plan_from_json(items, str(path))
