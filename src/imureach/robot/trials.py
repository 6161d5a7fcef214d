"""The reaches of the rendezvous study: the training participant and two participants not in
training, each with their own stance, reaching to arbitrary points over the board from arbitrary
start poses (the simulator's test split; seeds apart from any training campaign)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from imureach.data.schema import IMU_CHANNELS
from imureach.errors import InputError
from imureach.sim.config import PAPER_PARTICIPANTS, ProtocolConfig, SimulatorConfig, StanceConfig
from imureach.sim.simulator import simulate_dataset

# The paper's success rates within 60 mm, 15 reaches each (Table: demonstration).
PAPER_SUCCESS = {"p1": 0.933, "p2": 0.800, "p3": 0.866}
TRAINED = "p1"  # the models learnt from p1 only; p2 and p3 are never in training


def stance_of(name: str) -> StanceConfig:
    """Each person stands at a distance from the workspace that suits their arm: the training
    stance's shoulder distance scaled by arm length relative to p1's."""
    base = StanceConfig()
    person, reference = PAPER_PARTICIPANTS[name], PAPER_PARTICIPANTS[TRAINED]
    scale = (person.upper_arm_m + person.forearm_m) / (reference.upper_arm_m + reference.forearm_m)
    low, high = base.shoulder_distance_m
    return dataclasses.replace(base, shoulder_distance_m=(round(low * scale, 4), round(high * scale, 4)))


def campaign(name: str, reaches: int, seed: int) -> SimulatorConfig:
    """Enough test reaches of participant ``name`` (one per cell per round, in random order),
    with the training campaign's band (device seed 0)."""
    rounds = -(-reaches // 42)
    person = PAPER_PARTICIPANTS[name]
    protocol = ProtocolConfig(train_per_cell=0, test_per_cell=rounds, test_sessions=max(1, min(rounds, 3)))
    people = {"participants": (person,)} if name == TRAINED else {"participants": (), "heldout_participants": (person,)}
    return SimulatorConfig(seed=seed, device_seed=0, protocol=protocol, stance=stance_of(name), **people)


@dataclass(frozen=True)
class Reaches:
    """``reaches`` simulated reaches of one participant. Per reach: IMU (E, T, 18) in the dataset's
    units; wrist, elbow, shoulder (E, T, 3) m, board frame (motion capture); motion end (E,) s;
    target cell (E,)."""

    participant: str
    sample_rate_hz: float
    imu: np.ndarray
    wrist: np.ndarray
    elbow: np.ndarray
    shoulder: np.ndarray
    motion_end_s: np.ndarray
    cells: np.ndarray

    def __len__(self) -> int:
        return len(self.imu)


def simulate_reaches(name: str, reaches: int, seed: int) -> Reaches:
    if name not in PAPER_SUCCESS:
        raise InputError(f"unknown participant {name!r}: use one of {sorted(PAPER_SUCCESS)}")
    if reaches < 1:
        raise InputError(f"reaches must be at least 1, got {reaches}")
    seed += list(PAPER_SUCCESS).index(name)  # each person their own reaches
    config = campaign(name, reaches, seed)
    dataset = simulate_dataset(config)
    pick = np.sort(np.random.default_rng(seed).permutation(dataset.n_episodes)[:reaches])

    def xyz(marker: str) -> np.ndarray:
        return dataset.frames(tuple(f"{marker}_{a}" for a in "xyz"))[pick]

    return Reaches(
        participant=name, sample_rate_hz=config.protocol.sample_rate_hz,
        imu=dataset.frames(IMU_CHANNELS)[pick].astype(np.float32),
        wrist=xyz("wrist"), elbow=xyz("elbow"), shoulder=xyz("shoulder"),
        motion_end_s=dataset.frames(("motion_end_s",))[pick, 0, 0],
        cells=np.asarray(dataset.episodes().target_cell)[pick],
    )
