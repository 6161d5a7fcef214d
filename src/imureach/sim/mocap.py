"""What a motion-capture system would have exported of the simulated device's reaches.

The take runs on its own clock: it starts before the device, its clock runs slightly fast, the
start time it writes comes from a computer whose wall clock is off, and markers are occluded now
and then. Its frame is the lab's (Motive's Y-up), with the board a tracked rigid body, so every
step of a real import (reading, board frame, alignment, resampling) is exercised. Where the
person wears the torso band, the take tracks a rigid body defined on it (its true rotation).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imureach.atomic import write_file
from imureach.data.schema import MARKERS
from imureach.errors import InputError
from imureach.record.mocap import MocapTake, continuous, write_generic, write_motive

# board axes in Motive's lab frame (Y up): board x -> X, board y (into the board) -> -Z, board z (up) -> Y
BOARD_IN_LAB_WXYZ = np.array([np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0])  # -90 deg about X
BOARD_ORIGIN_IN_LAB_M = np.array([0.42, 1.20, -1.55])


@dataclass(frozen=True)
class MocapExportConfig:
    path: Path
    format: str = "motive"  # or "generic"
    rate_hz: float = 120.0
    lead_s: float = 2.0  # the take starts this long before the device's first sample
    drift_ppm: float = 40.0  # the mocap clock runs this much fast against the host's
    start_clock_error_s: float = 0.35  # the take's written start time is this far off
    occlusions_per_s: float = 0.05  # per marker
    occlusion_s: tuple[float, float] = (0.02, 0.15)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.format not in ("motive", "generic"):
            raise InputError(f"mocap format must be 'motive' or 'generic', got {self.format!r}")
        if self.rate_hz <= 0 or self.lead_s < 0:
            raise InputError("mocap: rate_hz must be positive and lead_s not negative")

    def mocap_time(self, unix_s: np.ndarray, take_start_unix_s: float) -> np.ndarray:
        """The take's clock (s) at true Unix times."""
        return (np.asarray(unix_s) - take_start_unix_s) * (1.0 + self.drift_ppm * 1e-6)

    def unix_time(self, mocap_s: np.ndarray, take_start_unix_s: float) -> np.ndarray:
        """The true Unix times (s) at which the take's clock read ``mocap_s``: ``mocap_time``'s inverse."""
        return take_start_unix_s + np.asarray(mocap_s) / (1.0 + self.drift_ppm * 1e-6)


class MocapRecorder:
    """Collects the markers of every sample the device sends; ``write`` exports the take."""

    def __init__(self, config: MocapExportConfig, unix_start_s: float, period_s: float) -> None:
        self.config = config
        self.unix_start_s = unix_start_s  # the device's sample k is due at unix_start_s + k * period_s
        self.period_s = period_s
        self._chunks: list[tuple[int, np.ndarray, np.ndarray | None]] = []

    def add(self, first_seq: int, markers_m: np.ndarray, torso_quat: np.ndarray | None = None) -> None:
        """(K, 9) markers (m, board frame) of samples first_seq, first_seq + 1, ...; with the torso
        band, (K, 4) w, x, y, z its true rotation to the board frame."""
        self._chunks.append((first_seq, markers_m, torso_quat))

    def write(self, samples_sent: int) -> Path | None:
        if not self._chunks or samples_sent < 2:
            return None
        markers = np.concatenate([m for _, m, _ in self._chunks])[:samples_sent]
        torso = None
        if all(t is not None for _, _, t in self._chunks):
            torso = np.concatenate([t for _, _, t in self._chunks])[:samples_sent]
        take = self.take(markers, torso)
        board_pose = np.tile(np.concatenate([BOARD_IN_LAB_WXYZ, BOARD_ORIGIN_IN_LAB_M]), (len(take.time_s), 1))
        write = write_motive if self.config.format == "motive" else write_generic
        write_file(self.config.path, lambda staging: write(take, staging, board_pose))
        return self.config.path

    def take(self, markers_m: np.ndarray, torso_quat: np.ndarray | None = None) -> MocapTake:
        """The take of (K, 9) per-sample markers (and (K, 4) torso rotations): resampled at the mocap
        rate on its own clock (rotations interpolated along the short arc)."""
        config = self.config
        rng = np.random.default_rng(config.seed)
        sample_unix = self.unix_start_s + np.arange(len(markers_m)) * self.period_s
        take_start = self.unix_start_s - config.lead_s
        end = config.mocap_time(sample_unix[-1], take_start)
        time_s = np.arange(0.0, end, 1.0 / config.rate_hz)
        true_unix = config.unix_time(time_s, take_start)
        positions = {}
        for i, name in enumerate(MARKERS):
            columns = [np.interp(true_unix, sample_unix, markers_m[:, 3 * i + a], left=np.nan) for a in range(3)]
            positions[name] = self._occlude(time_s, np.stack(columns, axis=1), rng)
        rotation = None
        if torso_quat is not None:
            steady = continuous(torso_quat)
            rotation = np.stack([np.interp(true_unix, sample_unix, steady[:, a], left=np.nan) for a in range(4)],
                                axis=1)
            rotation = self._occlude(time_s, rotation / np.linalg.norm(rotation, axis=1, keepdims=True), rng)
        return MocapTake(time_s, positions, config.path.name, take_start + config.start_clock_error_s, rotation)

    def _occlude(self, time_s: np.ndarray, positions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        duration = time_s[-1] - time_s[0]
        for _ in range(rng.poisson(self.config.occlusions_per_s * duration)):
            start = rng.uniform(time_s[0], time_s[-1])
            positions[(time_s >= start) & (time_s < start + rng.uniform(*self.config.occlusion_s))] = np.nan
        return positions
