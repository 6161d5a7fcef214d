"""Simulated reaches drawn one by one or in a batch, for the parts that play or replay reaches
rather than read a dataset: the simulated band's and the rendezvous study's.

Both come from the simulator's test split, with the band of the campaign seeded ``device_seed``
(the training campaign's, 0, by default); they differ in who reaches and how reaches are picked:

- ``band_reaches``: the default participant, a reach to every cell per simulated campaign, in
  the campaign's order (endless) or to a plan's cells in order; one ``BandReach`` at a time, as
  the band plays it (``played_frames`` adds the rest before and the hold after).
- ``study_reaches``: a number of reaches of one of the paper's participants (p2 and p3 never in
  training, each person with their own stance), picked at random; one ``Reaches`` batch.

Either may carry the third band, on the sternum (``torso=True``): the torso is simulated from its
own random streams, so the arm's readings, markers and targets are those of the two-band reaches.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from imureach.data.board import Board
from imureach.data.schema import IMU_CHANNELS, MARKER_COLUMNS
from imureach.errors import InputError
from imureach.sim.config import PAPER_PARTICIPANTS, ProtocolConfig, SimulatorConfig, StanceConfig, TorsoConfig
from imureach.sim.simulator import simulate_dataset

TRAINED = "p1"  # the study's models learnt from p1 only; p2 and p3 are never in training


@dataclass(frozen=True)
class BandReach:
    """One simulated reach as the band plays it: (T, 18) values, SI units, and its truth; with the
    torso band also its (T, 9) readings (TORSO_CHANNELS order) and true rotation."""

    imu: np.ndarray
    target_cell: str
    target_m: np.ndarray
    final_wrist_m: np.ndarray
    onset_frame: int
    markers_m: np.ndarray  # (T, 9) shoulder, elbow, wrist (x, y, z), m, board frame, as mocap saw them
    torso: np.ndarray | None = None  # (T, 9) float32 gyro rad/s, accel m/s^2, mag uT, sternum sensor frame
    torso_quat: np.ndarray | None = None  # (T, 4) w, x, y, z: the sternum sensor's true rotation to the board


def _campaign_reaches(campaign: int, device_seed: int, torso: bool = False) -> list[BandReach]:
    """One simulated campaign of the default participant: a reach to every cell, one donning."""
    config = SimulatorConfig(seed=campaign, device_seed=device_seed,
                             protocol=ProtocolConfig(train_per_cell=0, test_per_cell=1, test_sessions=1),
                             torso=TorsoConfig(enabled=torso))
    dataset = simulate_dataset(config)
    imu = dataset.imu()
    markers = dataset.frames(MARKER_COLUMNS)
    target = dataset.frames(("target_x", "target_y", "target_z"))[:, 0]
    onset = dataset.frames(("onset_s",))[:, 0, 0]
    cells = dataset.episodes().target_cell
    rate = config.protocol.sample_rate_hz
    sternum = (dataset.torso(), dataset.torso_quat()) if torso else (None, None)
    return [BandReach(imu[e], str(cells[e]), target[e], markers[e, -1, 6:9], int(np.ceil(onset[e] * rate)),
                      markers[e], *(None if band is None else band[e] for band in sternum))
            for e in range(len(imu))]


def band_reaches(seed: int, device_seed: int = 0, plan: tuple[str, ...] | None = None,
                 torso: bool = False) -> Iterator[BandReach]:
    """Reaches of the default participant, all with the band of the campaign seeded ``device_seed``:
    endless, 42 per simulated campaign (one per cell); or, with a ``plan``, to its cells in order.
    ``torso``: with the sternum band's readings too (the arm's are the same)."""
    campaign = seed
    if plan is None:
        while True:
            yield from _campaign_reaches(campaign, device_seed, torso)
            campaign += 1
    for cell in plan:
        Board().cell_index(cell)  # a cell off the board would be waited for forever
    waiting: dict[str, list[BandReach]] = {}
    for cell in plan:
        while not waiting.get(cell):
            for reach in _campaign_reaches(campaign, device_seed, torso):
                waiting.setdefault(reach.target_cell, []).append(reach)
            campaign += 1
        yield waiting[cell].pop(0)


def played_frames(frames: np.ndarray, rest: int, hold: int, last: bool = False) -> np.ndarray:
    """The reach's first frame ``rest`` times, the reach, then its last frame ``hold`` times; after
    the last reach the arm rests ``rest`` longer, as a person would, before the link closes."""
    after = hold + (rest if last else 0)
    return np.concatenate([np.repeat(frames[:1], rest, axis=0), frames, np.repeat(frames[-1:], after, axis=0)])


def stance_of(name: str) -> StanceConfig:
    """Each person stands at a distance from the workspace that suits their arm: the training
    stance's shoulder distance scaled by arm length relative to p1's."""
    base = StanceConfig()
    person, reference = PAPER_PARTICIPANTS[name], PAPER_PARTICIPANTS[TRAINED]
    scale = (person.upper_arm_m + person.forearm_m) / (reference.upper_arm_m + reference.forearm_m)
    low, high = base.shoulder_distance_m
    return dataclasses.replace(base, shoulder_distance_m=(round(low * scale, 4), round(high * scale, 4)))


SESSIONS = ("handover", "shuffled")
# a hand-over session keeps a stance this many reaches, (fewest, most) (docs/simulator.md)
HANDOVER_BLOCK_REACHES = (4, 12)


def study_campaign(name: str, reaches: int, seed: int, session: str = "shuffled",
                   torso: bool = False) -> SimulatorConfig:
    """Enough test reaches of participant ``name`` (one per cell per round, in random order),
    with the training campaign's band (device seed 0). ``session`` "shuffled": up to three
    donnings and a new stance every reach, as the recording protocol; "handover": one donning,
    and the person keeps a stance for a block of reaches (HANDOVER_BLOCK_REACHES). ``torso``:
    the person wears the sternum band too."""
    if session not in SESSIONS:
        raise InputError(f"session must be one of {', '.join(SESSIONS)}, got {session!r}")
    rounds = -(-reaches // 42)
    person = PAPER_PARTICIPANTS[name]
    sessions = 1 if session == "handover" else max(1, min(rounds, 3))
    protocol = ProtocolConfig(train_per_cell=0, test_per_cell=rounds, test_sessions=sessions)
    stance = stance_of(name)
    if session == "handover":
        stance = dataclasses.replace(stance, block_reaches=HANDOVER_BLOCK_REACHES)
    people = {"participants": (person,)} if name == TRAINED else {"participants": (), "heldout_participants": (person,)}
    return SimulatorConfig(seed=seed, device_seed=0, protocol=protocol, stance=stance,
                           torso=TorsoConfig(enabled=torso), **people)


@dataclass(frozen=True)
class Reaches:
    """``reaches`` simulated reaches of one participant. Per reach: IMU (E, T, 18) in the dataset's
    units; wrist, elbow, shoulder (E, T, 3) m, board frame (motion capture); motion end (E,) s;
    target cell (E,); where the sternum band was worn, its readings (E, T, 9) float32 in
    TORSO_CHANNELS order and the dataset's units (None without it); the donning each reach was made
    in (E,) (the bands put on once per donning; None: all one)."""

    participant: str
    sample_rate_hz: float
    imu: np.ndarray
    wrist: np.ndarray
    elbow: np.ndarray
    shoulder: np.ndarray
    motion_end_s: np.ndarray
    cells: np.ndarray
    torso: np.ndarray | None = None
    donning: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.imu)

    def stance_block(self, moved_m: float = 0.015) -> np.ndarray:
        """(E,) int: which stance each reach was made in, in order: a new one wherever the shoulder
        at the reach's start moved more than ``moved_m`` from the reach before (within a stance it
        moves by postural sway, a few mm)."""
        start = self.shoulder[:, 0]
        moved = np.linalg.norm(np.diff(start, axis=0), axis=1) > moved_m
        return np.concatenate([[0], np.cumsum(moved)])

    def drop_first(self, count: int) -> "Reaches":
        """The reaches after the first ``count`` (those went to calibration touches)."""
        per_reach = ("imu", "wrist", "elbow", "shoulder", "motion_end_s", "cells", "torso", "donning")
        return dataclasses.replace(self, **{f: getattr(self, f)[count:] for f in per_reach
                                            if getattr(self, f) is not None})


def study_reaches(name: str, reaches: int, seed: int, session: str = "shuffled", torso: bool = False) -> Reaches:
    """``reaches`` test reaches of the paper's participant ``name`` (p1, p2 or p3) from a campaign
    seeded ``seed`` plus the participant's place in the paper's order: picked at random (session
    "shuffled"), or the session's first ones in the order made ("handover"; ``study_campaign``).
    ``torso``: with the sternum band's readings (``Reaches.torso``); the same reaches otherwise."""
    if name not in PAPER_PARTICIPANTS:
        raise InputError(f"unknown participant {name!r}: use one of {sorted(PAPER_PARTICIPANTS)}")
    if reaches < 1:
        raise InputError(f"reaches must be at least 1, got {reaches}")
    seed += list(PAPER_PARTICIPANTS).index(name)  # each person their own reaches
    config = study_campaign(name, reaches, seed, session, torso)
    dataset = simulate_dataset(config)
    if session == "handover":
        pick = np.arange(reaches)
    else:
        pick = np.sort(np.random.default_rng(seed).permutation(dataset.n_episodes)[:reaches])

    def xyz(marker: str) -> np.ndarray:
        return dataset.frames(tuple(f"{marker}_{a}" for a in "xyz"))[pick]

    return Reaches(
        participant=name, sample_rate_hz=config.protocol.sample_rate_hz,
        imu=dataset.frames(IMU_CHANNELS)[pick].astype(np.float32),
        wrist=xyz("wrist"), elbow=xyz("elbow"), shoulder=xyz("shoulder"),
        motion_end_s=dataset.frames(("motion_end_s",))[pick, 0, 0],
        cells=np.asarray(dataset.episodes().target_cell)[pick],
        torso=dataset.torso()[pick] if torso else None,
        donning=np.asarray(dataset.episodes().session)[pick],
    )
