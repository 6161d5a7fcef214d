"""``imureach calibrate``: a new person in one minute.

The person stands where they will work and touches K prompted cells with the palm, holding each
until the next prompt. The touches are recorded as a guided recording session is (every sample on
disk as it arrives, an episode per touch); the cell of each touch, not motion capture, labels it;
the profile is fitted from them (imureach.calibration) and written atomically. From a dataset
(``replay:DATASET``), the participant's first K episodes stand for the touches.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imureach.data.board import Board
from imureach.data.dataset import read_dataset
from imureach.data.schema import IMU_CHANNELS, TORSO_CHANNELS
from imureach.errors import InputError
from imureach.record.build import BuildConfig, recorded_episodes
from imureach.record.plan import Prompt
from imureach.record.recording import Recording


@dataclass(frozen=True)
class TouchEpisode:
    cell: str
    imu: np.ndarray  # (T, 18) IMU values, dataset units, from before the reach to the hold
    torso: np.ndarray | None = None  # (T, 9) the sternum band's readings (NaN where it had none); None: two bands


def spread_cells(board: Board, count: int) -> list[str]:
    """``count`` cells spread over the board: the one nearest its centre, then each next the cell
    farthest from those chosen (touches far apart constrain the correction best)."""
    if not 1 <= count <= board.n_cells:
        raise InputError(f"--touches must be 1 to {board.n_cells}, got {count}")
    names = board.cell_names()
    centres = np.array([board.cell_centre(name)[[0, 2]] for name in names])
    chosen = [int(np.argmin(np.linalg.norm(centres - centres.mean(axis=0), axis=1)))]
    while len(chosen) < count:
        distance = np.min(np.linalg.norm(centres[:, None] - centres[chosen][None], axis=2), axis=1)
        chosen.append(int(np.argmax(distance)))
    return [names[i] for i in chosen]


def touch_prompts(cells: list[str]) -> list[Prompt]:
    return [Prompt(number=n, block=0, cell=cell) for n, cell in enumerate(cells)]


def touches_from_recording(recording: Recording) -> list[TouchEpisode]:
    """The recorded touches: each prompted episode's window of samples, whole (a touch with lost
    samples is left out: it cannot be played as the stream was)."""
    header = recording.header
    length = header.window.length
    segments = recording.segments()
    touches = []
    for episode in recorded_episodes(recording, BuildConfig()):
        segment = segments[episode.segment]
        first = int(np.searchsorted(segment.counter, episode.start_counter))
        counters = segment.counter[first:first + length]
        if len(counters) == length and (counters == episode.start_counter + np.arange(length)).all():
            torso = None if segment.torso is None else segment.torso[first:first + length]
            touches.append(TouchEpisode(str(episode.prompted_cell), segment.values[first:first + length], torso))
    if not touches:
        raise InputError(f"{recording.folder}: no whole touch recorded (each lost samples or none was made); "
                         "calibrate again")
    return touches


def touches_from_dataset(folder: Path, participant: str, count: int, cells: list[str] | None = None
                         ) -> list[TouchEpisode]:
    """The participant's first ``count`` episodes (to ``cells`` only, if given), in the dataset's order."""
    dataset = read_dataset(folder)
    table = dataset.episodes()
    names = [p.name for p in dataset.meta.participants]
    if participant not in names:
        raise InputError(f"{folder} has no participant {participant!r} (it has {', '.join(names)}); "
                         "use --participant with one of them")
    mine = np.flatnonzero(np.asarray(table.participant) == participant)
    if cells is not None:
        mine = mine[np.isin(np.asarray(table.target_cell)[mine], cells)]
    if len(mine) < count:
        raise InputError(f"{folder} holds {len(mine)} episodes of {participant} to those cells, fewer than the "
                         f"{count} touches asked for; ask for fewer (--touches)")
    imu = dataset.frames(IMU_CHANNELS)
    torso = dataset.frames(TORSO_CHANNELS) if dataset.has_torso else None
    return [TouchEpisode(str(table.target_cell[e]), imu[e], None if torso is None else torso[e])
            for e in mine[:count]]
