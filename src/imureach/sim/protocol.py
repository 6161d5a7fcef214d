"""The recording protocol: which cell each reach goes to, in which split and donning session.

As in the paper: every cell is reached the same number of times, in random order, and the
device is taken off and put back on between blocks (sessions), in both splits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.sim.config import SimulatorConfig


@dataclass(frozen=True)
class EpisodeTable:
    """One entry per episode, each an (E,) array in dataset order."""

    participant: np.ndarray  # int, index into SimulatorConfig participants + heldout_participants
    split: np.ndarray  # str, 'train' or 'test'
    session: np.ndarray  # int, unique per donning across the dataset
    cell: np.ndarray  # str, e.g. 'C3'

    def __len__(self) -> int:
        return len(self.cell)


def plan_protocol(config: SimulatorConfig, rng: np.random.Generator) -> EpisodeTable:
    cells = np.array(config.board.cell_names(), dtype=object)
    protocol = config.protocol
    blocks: list[tuple[int, str, int, int]] = []  # participant, split, per_cell, sessions
    for split, per_cell, sessions in (
        ("train", protocol.train_per_cell, protocol.train_sessions),
        ("test", protocol.test_per_cell, protocol.test_sessions),
    ):
        if per_cell == 0:
            continue
        for index in range(len(config.participants)):
            blocks.append((index, split, per_cell, sessions))
        if split == "test":
            offset = len(config.participants)
            blocks += [(offset + i, split, per_cell, sessions) for i in range(len(config.heldout_participants))]
    parts: list[EpisodeTable] = []
    next_session = 0
    for participant, split, per_cell, sessions in blocks:
        order = rng.permutation(np.repeat(cells, per_cell))
        session = next_session + (np.arange(len(order)) * sessions) // len(order)
        next_session += sessions
        parts.append(
            EpisodeTable(
                participant=np.full(len(order), participant),
                split=np.full(len(order), split, dtype=object),
                session=session,
                cell=order,
            )
        )
    return EpisodeTable(*(np.concatenate([getattr(p, f) for p in parts]) for f in EpisodeTable.__dataclass_fields__))
