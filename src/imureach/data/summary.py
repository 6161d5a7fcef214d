"""``imureach data info``: a short human-readable description of a dataset."""

from __future__ import annotations

import numpy as np

from imureach.data.dataset import Dataset
from imureach.data.schema import BANDS, TORSO_BAND


def _range(values: np.ndarray, unit: str, digits: int = 2) -> str:
    return f"{values.min():.{digits}f}-{values.max():.{digits}f} {unit} (median {np.median(values):.{digits}f})"


def summarize(dataset: Dataset, name: str = "") -> list[str]:
    meta, info = dataset.meta, dataset.episodes()
    source = meta.source
    lines = [
        f"dataset {name}".rstrip() + f" (schema v{meta.schema_version}, {meta.content_hash[:19] or 'no hash'})",
        f"source: {source.get('kind', 'unknown')}"
        + (f", seed {source['seed']}" if "seed" in source else "")
        + (f", imureach {source['imureach_version']}" if "imureach_version" in source else ""),
        f"episodes: {dataset.n_episodes} ("
        + ", ".join(f"{split} {count}" for split, count in meta.splits.items())
        + f") of {meta.episode_length} frames at {meta.sample_rate_hz:g} Hz ({meta.duration_s:.2f} s)",
    ]
    for participant in meta.participants:
        chosen = info.participant == participant.name
        per_split = ", ".join(f"{s} {int((info.split[chosen] == s).sum())}" for s in meta.splits)
        sessions = len(np.unique(info.session[chosen]))
        lines.append(
            f"participant {participant.name}: {participant.arm} arm, upper arm {participant.upper_arm_m * 100:.1f} cm, "
            f"forearm {participant.forearm_m * 100:.1f} cm, height {participant.height_m:.2f} m; "
            f"{per_split}; {sessions} sessions"
        )
    board = meta.board
    for split in meta.splits:
        cells, counts = np.unique(info.target_cell[info.split == split], return_counts=True)
        lines.append(
            f"cells ({split}): {len(cells)} of {board.n_cells} reached, {counts.min()}-{counts.max()} reaches per cell"
        )
    if dataset.has("onset_s"):
        onset = dataset.frames(("onset_s",))[:, 0, 0]
        duration = dataset.frames(("motion_end_s",))[:, 0, 0] - onset
        lines.append(f"motion onset: {_range(onset, 's')}; duration: {_range(duration, 's')}")
    bands = BANDS + ((TORSO_BAND,) if dataset.has_torso else ())
    lines.append(f"bands: {', '.join(bands)}" + ("" if dataset.has_torso else " (no torso band)"))
    for band in bands:
        gyro = np.linalg.norm(dataset.frames(tuple(f"{band}_gyro_{a}" for a in "xyz")), axis=-1)
        accel = np.linalg.norm(dataset.frames(tuple(f"{band}_accel_{a}" for a in "xyz")), axis=-1)
        mag = np.linalg.norm(dataset.frames(tuple(f"{band}_mag_{a}" for a in "xyz")), axis=-1)
        lines.append(
            f"{band}: |gyro| max {gyro.max():.2f} rad/s, |accel| {accel.min():.1f}-{accel.max():.1f} m/s^2, "
            f"|mag| {mag.min():.1f}-{mag.max():.1f} uT"
        )
    wrist = dataset.frames(("wrist_x", "wrist_y", "wrist_z"))
    travel = np.linalg.norm(wrist[:, -1] - wrist[:, 0], axis=-1)
    lines.append(f"wrist travel per reach: {_range(travel, 'm')}")
    return lines
