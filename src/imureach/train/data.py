"""Episodes as arrays for training and evaluation, and the validation split by session."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from imureach.data.dataset import Dataset, donning_labels
from imureach.data.schema import IMU_CHANNELS
from imureach.errors import InputError
from imureach.models.body import body_of


@dataclass(frozen=True)
class EpisodeArrays:
    """Episodes of one split, (E, ...) arrays in dataset order."""

    imu: np.ndarray  # (E, T, 18) float32, IMU_CHANNELS order, physical units
    wrist: np.ndarray  # (E, T, 3) float32, wrist marker, m, board frame
    session: np.ndarray  # (E,)
    participant: np.ndarray  # (E,) str
    target_cell: np.ndarray  # (E,) str
    episode_index: np.ndarray  # (E,)
    body_m: np.ndarray  # (E, 3) float32 m: each episode's participant's height, upper arm, forearm (models.body)
    torso: np.ndarray | None = None  # (E, T, 9) float32, TORSO_CHANNELS order; None: a two-band dataset

    def __len__(self) -> int:
        return len(self.session)

    @property
    def donnings(self) -> np.ndarray:
        """(E,) str: each episode's donning (imureach.data.dataset.donning_labels)."""
        return donning_labels(self.participant, self.session)

    @property
    def final_wrist(self) -> np.ndarray:
        """(E, 3) m: the label of the target models, the wrist at the episode's last frame."""
        return self.wrist[:, -1]

    def subset(self, mask: np.ndarray) -> "EpisodeArrays":
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        return EpisodeArrays(**{name: None if value is None else value[mask] for name, value in values.items()})


def episode_arrays(dataset: Dataset, split: str | None) -> EpisodeArrays:
    info = dataset.episodes(split)
    return EpisodeArrays(
        imu=dataset.frames(IMU_CHANNELS, split).astype(np.float32),
        wrist=dataset.frames(("wrist_x", "wrist_y", "wrist_z"), split).astype(np.float32),
        session=info.session,
        participant=info.participant,
        target_cell=info.target_cell,
        episode_index=info.episode_index,
        body_m=episode_bodies(dataset, info.participant),
        torso=dataset.torso(split) if dataset.has_torso else None,
    )


def episode_bodies(dataset: Dataset, participants: np.ndarray) -> np.ndarray:
    """(E, 3) float32 m: the body inputs (imureach.models.body) of each episode's participant."""
    bodies = {p.name: body_of(p) for p in dataset.meta.participants}
    return np.array([bodies[name] for name in participants], dtype=np.float32).reshape(len(participants), 3)


def split_by_session(arrays: EpisodeArrays, val_sessions: int) -> tuple[EpisodeArrays, EpisodeArrays]:
    """Hold out the last ``val_sessions`` donning sessions for validation: never split a session.
    With several participants, each one's last ``val_sessions`` sessions, so that validation (and
    the epoch it selects) sees every body, not only the last one's."""
    people = np.unique(arrays.participant)
    if len(people) > 1:
        held_out = np.zeros(len(arrays), dtype=bool)
        for person in people:
            mine = arrays.participant == person
            held_out |= mine & _last_sessions(arrays.session[mine], arrays.session, val_sessions, f" of {person}")
        return arrays.subset(~held_out), arrays.subset(held_out)
    held_out = _last_sessions(arrays.session, arrays.session, val_sessions)
    return arrays.subset(~held_out), arrays.subset(held_out)


def _last_sessions(among: np.ndarray, session: np.ndarray, count: int, whose: str = "") -> np.ndarray:
    """(E,) mask of ``session`` in the last ``count`` of the sessions ``among``."""
    sessions = np.unique(among)
    if count < 1 or count >= len(sessions):
        raise InputError(
            f"validation needs 1 to {len(sessions) - 1} of the {len(sessions)} training sessions{whose}, got "
            f"val_sessions={count}; simulate more sessions (--train-sessions) or change val_sessions"
        )
    return np.isin(session, sessions[-count:])
