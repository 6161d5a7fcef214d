"""Datasets and recordings as MCAP files of ROS 2 messages (docs/ros.md): the stream's IMU and
MagneticField topics and /tf, plus a dataset's motion-capture wrist and target, each episode
announced on /imureach/episode. Written atomically (a hidden file renamed into place)."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imureach.atomic import write_file
from imureach.data.dataset import Dataset, read_dataset
from imureach.data.schema import IMU_CHANNELS, TARGET_COLUMNS
from imureach.errors import InputError
from imureach.outputs import DATASET, RECORDING, what_is
from imureach.record.build import sample_times
from imureach.record.recording import Recording, read_recording
from imureach.ros.messages import unix_ns
from imureach.ros.writer import (
    EPISODE_TOPIC,
    TRUE_TARGET_TOPIC,
    TRUE_WRIST_TOPIC,
    McapLog,
    check_mcap_path,
    require_mcap,
)

GAP_S = 1.0  # between a dataset's episodes on the file's timeline, so each stands apart in a plot
WRIST_COLUMNS = ("wrist_x", "wrist_y", "wrist_z")


@dataclass(frozen=True)
class Exported:
    path: Path
    kind: str  # "dataset" or "recording"
    episodes: int  # episodes announced on /imureach/episode
    samples: int
    counts: dict[str, int]  # messages per topic


def export_folder(folder: Path, out: Path, episode: int | None = None) -> Exported:
    """A dataset or a recording folder (told by dataset.json or recording.json) to ``out``; for
    a dataset ``episode`` is an episode_index, for a recording a prompt number."""
    kind = what_is(folder)
    if kind == DATASET:
        return export_dataset(read_dataset(folder), out, episode)
    if kind == RECORDING:
        return export_recording(read_recording(folder), out, episode)
    missing = "does not exist" if not folder.exists() else "is not a dataset or a recording folder"
    raise InputError(f"{folder}: {missing} (expected a folder with dataset.json or recording.json); make one with "
                     "`imureach simulate --out DIR` or `imureach record --out DIR`")


def _write(out: Path, fill: Callable[[McapLog], tuple[int, int]], kind: str) -> Exported:
    """``fill(log)`` writes the messages and returns (episodes, samples); the file appears whole or not at all."""
    check_mcap_path(out, "data mcap --out")
    require_mcap()

    def staged(staging: Path) -> Exported:
        with open(staging, "wb") as handle:
            log = McapLog(handle)
            episodes, samples = fill(log)
            log.finish()
        return Exported(out, kind, episodes, samples, dict(log.counts))

    return write_file(out, staged)


def export_dataset(dataset: Dataset, out: Path, episode: int | None = None) -> Exported:
    """Every episode (or the one of episode_index ``episode``) in dataset order. The dataset has no
    wall clock: the k-th exported episode starts at k times ``stride_s`` (s after 1970-01-01),
    each frame at its start plus its ``timestamp``."""
    chosen = _chosen_episodes(dataset, episode)
    labels, board = dataset.episodes(), dataset.meta.board
    times = dataset.frames(("timestamp",))[..., 0]  # (E, T) s since each episode's start
    imu, wrist = dataset.frames(IMU_CHANNELS), dataset.frames(WRIST_COLUMNS)  # (E, T, 18), (E, T, 3) m
    torso = dataset.torso() if dataset.has_torso else None  # (E, T, 9) the torso band's readings
    target = dataset.frames(TARGET_COLUMNS)  # (E, T, 3) m, constant per episode
    stride = stride_s(dataset)

    def fill(log: McapLog) -> tuple[int, int]:
        for k, e in enumerate(chosen):
            stamps = [unix_ns(k * stride + float(t)) for t in times[e]]
            log.note(EPISODE_TOPIC, stamps[0], json.dumps(_dataset_label(labels, e)))
            for t, stamp in enumerate(stamps):
                log.sample(stamp, imu[e, t], None if torso is None else torso[e, t])
                log.transform(stamp, board)
                log.point(TRUE_WRIST_TOPIC, stamp, wrist[e, t])
                log.point(TRUE_TARGET_TOPIC, stamp, target[e, t])
        return len(chosen), len(chosen) * times.shape[1]

    return _write(out, fill, "dataset")


def stride_s(dataset: Dataset) -> float:
    """Seconds from one exported episode's start to the next's: the latest last frame's timestamp,
    rounded up to whole seconds, and ``GAP_S`` (3 s for the standard 2 s episodes)."""
    times = dataset.column("timestamp").reshape(-1, dataset.meta.episode_length)
    return math.ceil(float(times[:, -1].max())) + GAP_S


def _chosen_episodes(dataset: Dataset, episode: int | None) -> np.ndarray:
    index = dataset.episodes().episode_index
    if episode is None:
        return np.arange(len(index))
    found = np.flatnonzero(index == episode)
    if not len(found):
        raise InputError(f"--episode {episode}: no such episode_index in the dataset ({len(index)} episodes, "
                         f"{index.min()} to {index.max()}); `imureach data info DIR` summarises them")
    return found


def _dataset_label(labels, e: int) -> dict:
    return {"episode_index": int(labels.episode_index[e]), "split": str(labels.split[e]),
            "participant": str(labels.participant[e]), "session": int(labels.session[e]),
            "target_cell": str(labels.target_cell[e])}


def export_recording(recording: Recording, out: Path, prompt: int | None = None) -> Exported:
    """The whole stream, segment by segment, rests included (or the episode window of prompt
    ``prompt``), stamped with each sample's time: the band's own clock mapped onto Unix time
    through a line fitted to the arrival times (as ``imureach import mocap`` does)."""
    segments = recording.segments()
    if not segments:
        raise InputError(f"{recording.folder}: no samples recorded yet, so there is nothing to export")
    events = recording.episodes()
    windows = {number: (None, None) for number in segments} if prompt is None else _window(recording, prompt)
    board = recording.header.board

    def fill(log: McapLog) -> tuple[int, int]:
        episodes = samples = 0
        for number, (first, last) in sorted(windows.items()):
            segment, stamps = segments[number], [unix_ns(t) for t in sample_times(segments[number])]
            starts = {int(e["start_counter"]): e for e in events if int(e["segment"]) == number}
            for i in range(len(segment.counter))[first:last]:
                event = starts.get(int(segment.counter[i]))
                if event is not None:
                    log.note(EPISODE_TOPIC, stamps[i], json.dumps(_recording_label(event)))
                    episodes += 1
                log.sample(stamps[i], segment.values[i], None if segment.torso is None else segment.torso[i])
                log.transform(stamps[i], board)
                samples += 1
        return episodes, samples

    return _write(out, fill, "recording")


def _window(recording: Recording, prompt: int) -> dict[int, tuple[int, int]]:
    """{segment: (first row, end row)} of prompt ``prompt``'s episode."""
    events = [e for e in recording.episodes() if int(e["prompt"]) == prompt]
    if not events:
        done = sorted(recording.done_prompts())
        raise InputError(f"--episode {prompt}: the recording has no episode of prompt {prompt} (recorded prompts: "
                         f"{', '.join(map(str, done)) or 'none'})")
    event = events[-1]
    segment = recording.segments()[int(event["segment"])]
    first = int(np.searchsorted(segment.counter, int(event["start_counter"])))
    end = int(np.searchsorted(segment.counter, int(event["start_counter"]) + recording.header.window.length))
    return {int(event["segment"]): (first, end)}


def _recording_label(event: dict) -> dict:
    return {key: event[key] for key in ("prompt", "block", "cell", "segment", "start_counter", "onset_counter")
            if key in event}
