"""A dataset from a recording and its motion capture: align the clocks, cut the episodes, label them.

Each episode is the recorder's window around a detected onset (``EpisodeWindow``); its IMU
samples are taken as recorded, and the markers are resampled at the samples' times (mapped onto
the mocap clock by the fitted ``ClockFit``). The target is where the wrist ends; the cell is the
board cell in front of it. Episodes that cannot be labelled truthfully are left out, each with
its reason in the dataset's ``source.rejected``.

A recording with the torso band gives a dataset with it (schema version 2). The torso's short
drop-outs (up to ``max_torso_gap_s``) are filled linearly, block by block; where a longer one falls
in an episode, the dataset is built without the torso band (``torso_gaps`` "drop-band", the
default: every arm episode is kept, and ``BuildReport.torso_dropped`` says why) or without those
episodes ("drop-episodes").
"""

from __future__ import annotations

import dataclasses
import datetime
from dataclasses import dataclass, field

import numpy as np

import imureach
from imureach.data.check import checked_dataset
from imureach.data.dataset import Dataset
from imureach.data.meta import DatasetMeta
from imureach.data.schema import AXES, IMU_CHANNELS, MARKERS, SPLITS, TORSO_CHANNELS, TORSO_QUAT_COLUMNS
from imureach.errors import InputError
from imureach.record.align import AlignConfig, ClockFit, StartTimeMismatch, bridge_gaps, fit_clock, wrist_gyro
from imureach.record.mocap import MocapTake, continuous
from imureach.record.recording import Recording, StreamPart
from imureach.record.segment import detect_onsets


@dataclass(frozen=True)
class BuildConfig:
    align: AlignConfig = field(default_factory=AlignConfig)
    episodes: str = "events"  # "events": the recorder's episodes; "onsets": every onset in the stream
    # "mocap": each episode starts pre_onset_s before the wrist marker starts to move, as simulated
    # episodes do; "imu": where the recorder cut it (pre_onset_s before the gyroscope's onset)
    anchor: str = "mocap"
    clock_offset_s: float | None = None  # Unix minus mocap time, when a shared sync gives it: no search
    moving_speed_m_s: float = 0.05  # the wrist moves faster than this during a reach (onset_s, motion_end_s)
    max_final_speed_m_s: float = 0.15  # at the episode's end the hand rests at the target
    split: str | None = None  # None: the recording's own
    max_torso_gap_s: float = 0.1  # the torso band's drop-outs up to this long are filled linearly
    torso_gaps: str = "drop-band"  # a longer one in an episode: "drop-band" (the whole dataset's) or "drop-episodes"

    def __post_init__(self) -> None:
        if self.episodes not in ("events", "onsets"):
            raise InputError(f"episodes must be 'events' or 'onsets', got {self.episodes!r}")
        if self.anchor not in ("mocap", "imu"):
            raise InputError(f"anchor must be 'mocap' or 'imu', got {self.anchor!r}")
        if self.split is not None and self.split not in SPLITS:
            raise InputError(f"split must be one of {', '.join(SPLITS)}, got {self.split!r}")
        if self.torso_gaps not in TORSO_GAPS:
            raise InputError(f"torso gaps must be one of {', '.join(TORSO_GAPS)}, got {self.torso_gaps!r}")
        if not self.max_torso_gap_s >= 0:
            raise InputError(f"max_torso_gap_s must be >= 0 s, got {self.max_torso_gap_s!r}")


TORSO_GAPS = ("drop-band", "drop-episodes")


@dataclass(frozen=True)
class Episode:
    """Where one episode lies in the recording."""

    segment: int
    start_counter: int
    onset_counter: int
    block: int
    prompted_cell: str | None
    label: str  # how to name it in messages


@dataclass
class BuildReport:
    built: int = 0
    rejected: list[dict] = field(default_factory=list)
    clocks: list[dict] = field(default_factory=list)
    prompted_elsewhere: int = 0  # episodes whose hand ended in another cell than the one prompted
    # episodes whose window was moved to lie within the recorded samples: episode, samples (+ later, - earlier)
    moved: list[dict] = field(default_factory=list)
    torso_dropped: str | None = None  # why a recording with the torso band gave a dataset without it
    # the torso rigid body's rotation (torso_quat_*): "kept", None (no take tracks it), or why it is left out
    torso_rotation: str | None = None


def sample_times(segment: StreamPart) -> np.ndarray:
    """(N,) s, Unix clock: each sample's time, from a straight line through the arrival times
    against the sample counter (arrivals jitter with the USB link; the device's clock does not)."""
    counter = segment.counter.astype(np.float64)
    if len(counter) < 2:
        return segment.host_unix_s.copy()
    keep = np.ones(len(counter), dtype=bool)
    for _ in range(2):  # late arrivals (a busy host) are outliers, not clock
        slope, intercept = np.polyfit(counter[keep] - counter[0], segment.host_unix_s[keep], 1)
        residual = segment.host_unix_s - (intercept + slope * (counter - counter[0]))
        keep = residual <= np.percentile(residual[keep], 90) + 1e-4
    return intercept + slope * (counter - counter[0])


def recorded_episodes(recording: Recording, config: BuildConfig) -> list[Episode]:
    if config.episodes == "events":
        return [Episode(int(e["segment"]), int(e["start_counter"]), int(e["onset_counter"]), int(e["block"]),
                        str(e["cell"]), f"prompt {e['prompt']} ({e['cell']})") for e in recording.episodes()]
    found = []
    header = recording.header
    donnings = [(e["segment"], e["counter"], e["block"]) for e in recording.events
                if e["event"] == "donning" and "counter" in e]
    for number, segment in recording.segments().items():
        for onset in detect_onsets(segment, header.window, header.sample_rate_hz):
            block = max((b for s, c, b in donnings if (s, c) <= (number, onset.onset_counter)), default=0)
            found.append(Episode(number, onset.start_counter, onset.onset_counter, block, None,
                                 f"segment {number} sample {onset.start_counter}"))
    return found


def build_dataset(recording: Recording, takes: list[MocapTake], config: BuildConfig = BuildConfig()
                  ) -> tuple[Dataset, BuildReport]:
    report = BuildReport()
    segments = {n: _bridged_torso(s, recording.header.sample_rate_hz, config) for n, s in recording.segments().items()}
    times = {number: sample_times(segment) for number, segment in segments.items()}
    episodes = recorded_episodes(recording, config)
    if not episodes:
        raise InputError(f"{recording.folder}: no episodes recorded (use --episodes onsets to cut the stream at "
                         "every motion onset)")
    clocks = [_clock(segments, times, take, episodes, recording, config) for take in takes]
    report.clocks = [{"take": take.source, **clock.to_dict()} for take, clock in zip(takes, clocks)]
    tracks = [_tracks(t, config) for t in takes]
    built = []
    for episode in episodes:
        result = _label(episode, segments[episode.segment], times[episode.segment], takes, tracks, clocks,
                        recording, config)
        if isinstance(result, str):
            report.rejected.append({"episode": episode.label, "reason": result})
            continue
        if episode.prompted_cell is not None and result["cell"] != episode.prompted_cell:
            report.prompted_elsewhere += 1
        built.append((episode, result))
    if not built:
        reasons = "; ".join(sorted({r["reason"] for r in report.rejected}))
        raise InputError(f"{recording.folder}: no episode could be labelled ({reasons})")
    report.built = len(built)
    report.moved = [{"episode": e.label, "samples": r["moved"]} for e, r in built if r["moved"]]
    report.torso_dropped = _torso_dropped(built, config)
    report.torso_rotation = _torso_rotation(built, recording, report)
    dataset = _dataset(built, recording, config, takes, report)
    return checked_dataset(dataset, str(recording.folder)), report


def _bridged_torso(segment: StreamPart, rate_hz: float, config: BuildConfig) -> StreamPart:
    """The segment with the torso band's drop-outs of up to ``max_torso_gap_s`` of samples filled,
    each sensor's block (3 channels, as the device drops them) on its own; longer ones stay NaN."""
    if segment.torso is None:
        return segment
    time_s = segment.counter / rate_hz
    between = config.max_torso_gap_s + 1.0 / rate_hz + 1e-9  # from the last sample before to the first after
    blocks = [bridge_gaps(time_s, segment.torso[:, i:i + 3], between) for i in (0, 3, 6)]
    return dataclasses.replace(segment, torso=np.concatenate(blocks, axis=1))


def _torso_rotation(built: list[tuple[Episode, dict]], recording: Recording, report: BuildReport) -> str | None:
    """Whether the dataset keeps the torso's true rotation from the takes' torso rigid body:
    "kept" (every episode's take tracked it, never hidden longer than the markers may be), None
    where no take tracked it, else why not."""
    tracked = [r["torso_quat"] is not None for _, r in built]
    if not any(tracked):
        return None
    if not recording.header.torso:
        return "the take tracks the torso, but the recording has no torso band: its rotation is left out"
    if report.torso_dropped is not None:
        return "the torso band is left out, and its rotation with it"
    if not all(tracked):
        return (f"{tracked.count(False)} of {len(built)} episodes fall in takes without the torso rigid body: its "
                "rotation is left out")
    hidden = sum(bool(np.isnan(r["torso_quat"]).any()) for _, r in built)
    if hidden:
        return (f"the torso rigid body was hidden too long in {hidden} of {len(built)} episodes: its rotation is "
                "left out")
    return "kept"


def _torso_dropped(built: list[tuple[Episode, dict]], config: BuildConfig) -> str | None:
    """Why the dataset leaves the torso band out (None: it keeps it, or the recording had none)."""
    gaps = [e.label for e, r in built if r["torso"] is not None and np.isnan(r["torso"]).any()]
    if not gaps:
        return None
    return (f"the torso band was absent longer than {config.max_torso_gap_s:g} s in {len(gaps)} of {len(built)} "
            f"episodes (first: {gaps[0]})")


def _clock(segments, times, take: MocapTake, episodes: list[Episode], recording: Recording,
           config: BuildConfig) -> ClockFit:
    if config.clock_offset_s is not None:
        return ClockFit(config.clock_offset_s, 0.0, 1.0, float("nan"), 0.0, 0)
    order = sorted(segments)
    unix = np.concatenate([times[s] for s in order])
    gyro = np.concatenate([wrist_gyro(segments[s].values) for s in order])
    sort = np.argsort(unix)
    length = recording.header.window.length / recording.header.sample_rate_hz
    starts = [_start_time(e, segments, times) for e in episodes]
    windows = [(start, start + length) for start in starts if np.isfinite(start)]
    nominal = None if take.start_unix_s is None else take.start_unix_s - take.time_s[0]
    try:
        return fit_clock(unix[sort], gyro[sort], take.time_s, take.markers["elbow"], take.markers["wrist"], windows,
                         config.align, nominal)
    except StartTimeMismatch as error:
        raise InputError(_mismatch_message(take, float(unix[sort][0]), error)) from None
    except InputError as error:
        raise InputError(f"{take.source}: {error}") from None


def _mismatch_message(take: MocapTake, recording_start_unix_s: float, error: StartTimeMismatch) -> str:
    """Why a take whose start time is far from where its motion fits is refused: both times, and the way out."""
    return (f"{take.source}: its Capture Start Time is {_clock_text(take.start_unix_s)} and the recording started "
            f"at {_clock_text(recording_start_unix_s)}, but {error}: most likely a take of another session. Import "
            f"the take of this session; if the mocap computer's clock was off, give the offset with --clock-offset "
            f"SECONDS (Unix minus mocap time; {error.best_s:.3f} at the best match)")


def _clock_text(unix_s: float) -> str:
    """A wall-clock time in local time, to the millisecond, as the operator reads it."""
    moment = datetime.datetime.fromtimestamp(unix_s)
    return moment.strftime("%Y-%m-%d %H:%M:%S.") + f"{moment.microsecond // 1000:03d}"


def _tracks(take: MocapTake, config: BuildConfig) -> dict[str, np.ndarray]:
    """The take's markers with their short gaps filled, and its torso rotation where it has one
    (one hemisphere frame to frame, so that its components interpolate; key ``torso_quat``)."""
    tracks = {m: bridge_gaps(take.time_s, take.markers[m], config.align.max_marker_gap_s) for m in MARKERS}
    if take.torso_quat is not None:
        tracks["torso_quat"] = bridge_gaps(take.time_s, continuous(take.torso_quat), config.align.max_marker_gap_s)
    return tracks


def _start_time(episode: Episode, segments, times) -> float:
    segment = segments[episode.segment]
    index = int(np.searchsorted(segment.counter, episode.start_counter))
    return float(times[episode.segment][index]) if index < len(segment.counter) else float("nan")


def _label(episode: Episode, segment: StreamPart, times: np.ndarray, takes, tracks, clocks,
           recording: Recording, config: BuildConfig) -> dict | str:
    """The episode's arrays and labels, or why it cannot be labelled."""
    header = recording.header
    rate, length = header.sample_rate_hz, header.window.length
    onset = int(np.searchsorted(segment.counter, episode.onset_counter))
    if onset >= len(segment.counter):
        return "its samples are not in the recording"
    for take, track, clock in zip(takes, tracks, clocks):
        span = clock.to_mocap(times[[max(0, onset - round(2 * rate)), min(len(times) - 1, onset + length)]])
        if span[0] < take.time_s[0] or span[1] > take.time_s[-1]:
            continue
        start = episode.start_counter
        pre_onset = round(header.window.pre_onset_s * rate)
        if config.anchor == "mocap":
            start = _motion_start(segment, times, onset, clock, take.time_s, track["wrist"], config, rate) - pre_onset
        start, moved = _within_recorded(start, length, segment.counter, pre_onset)
        first = int(np.searchsorted(segment.counter, start))
        counters = segment.counter[first:first + length]
        expected = start + np.arange(length)
        if len(counters) < length or (counters != expected).any():
            missing = len(np.setdiff1d(expected, segment.counter))
            return f"{missing} of its {length} samples were lost on the link or not recorded"
        values = segment.values[first:first + length]
        if not np.isfinite(values).all():
            return "the device sent no value (or an infinite one) for some channels"
        torso = None if segment.torso is None else segment.torso[first:first + length]
        if torso is not None and np.isinf(torso).any():
            return "the device sent an infinite value for the torso band"
        if torso is not None and config.torso_gaps == "drop-episodes" and np.isnan(torso).any():
            return f"the torso band was absent longer than {config.max_torso_gap_s:g} s"
        labels = _labelled(values, clock.to_mocap(times[first:first + length]), take.time_s, track, header, config)
        return labels if isinstance(labels, str) else {**labels, "torso": torso, "start_counter": start,
                                                       "moved": moved}
    return "no motion-capture take covers it"


def _within_recorded(start: int, length: int, counter: np.ndarray, most: int) -> tuple[int, int]:
    """The window's first counter moved to lie within the recorded samples, and by how many
    samples (+ later, - earlier). The recording may start just before an episode's window, or,
    killed right after an episode, end with the recorder's own window, which the mocap anchor may
    pass by a few samples. It moves by at most ``most`` (the window's lead before the motion), so
    the motion's start stays inside; the hand's rest at the end is checked with the labels."""
    first, last = int(counter[0]), int(counter[-1])
    shift = first - start if start < first else min(0, last - (start + length - 1))
    if shift == 0 or abs(shift) > most or last - first + 1 < length:
        return start, 0
    return start + shift, shift


def _motion_start(segment: StreamPart, times: np.ndarray, onset: int, clock: ClockFit, take_time_s: np.ndarray,
                  wrist: np.ndarray, config: BuildConfig, rate: float) -> int:
    """The counter of the sample where the wrist started to move: from the IMU's onset (the
    hand is moving there) back to where the marker's speed was last below the threshold."""
    first = max(0, onset - round(2 * rate))
    at = clock.to_mocap(times[first:onset + 1])
    path = np.stack([np.interp(at, take_time_s, wrist[:, i]) for i in range(3)], axis=1)
    speed = np.linalg.norm(np.gradient(path, 1.0 / rate, axis=0), axis=1)
    still = np.flatnonzero(~(speed > config.moving_speed_m_s))  # NaN (hidden) counts as still
    return int(segment.counter[first + (still[-1] + 1 if len(still) else 0)])


def _labelled(values: np.ndarray, mocap_s: np.ndarray, take_time_s: np.ndarray, track: dict[str, np.ndarray],
              header, config: BuildConfig) -> dict | str:
    """Markers resampled at the samples' mocap times (``track``: the take's gap-bridged markers)."""
    markers = {}
    for name in MARKERS:
        markers[name] = np.stack([np.interp(mocap_s, take_time_s, track[name][:, i]) for i in range(3)], axis=1)
        if np.isnan(markers[name]).any():
            return f"the {name} marker was hidden longer than {config.align.max_marker_gap_s:g} s"
    rate = header.sample_rate_hz
    speed = np.linalg.norm(np.gradient(markers["wrist"], 1.0 / rate, axis=0), axis=1)
    if speed[-6:].mean() > config.max_final_speed_m_s:
        return (f"the hand still moved at {speed[-6:].mean():.2f} m/s when the episode ended (the reach took "
                f"longer than the {header.window.length / rate:g} s window)")
    target = markers["wrist"][-1]
    cell = header.board.cell_at(target[0], target[2])
    if not cell:
        return f"the hand ended off the board, at x {target[0]:+.2f} m, z {target[2]:+.2f} m"
    moving = np.flatnonzero(speed > config.moving_speed_m_s)
    onset = moving[0] / rate if len(moving) else np.nan
    end = (moving[-1] + 1) / rate if len(moving) else np.nan
    torso_quat = None
    if "torso_quat" in track:  # unit quaternions at the samples' times; NaN where hidden too long
        torso_quat = np.stack([np.interp(mocap_s, take_time_s, track["torso_quat"][:, i]) for i in range(4)], axis=1)
        torso_quat /= np.linalg.norm(torso_quat, axis=1, keepdims=True)
    return {"imu": values, "markers": markers, "target": target, "cell": cell, "onset_s": onset, "end_s": end,
            "torso_quat": torso_quat}


def _dataset(built: list[tuple[Episode, dict]], recording: Recording, config: BuildConfig,
             takes: list[MocapTake], report: BuildReport) -> Dataset:
    header = recording.header
    count, frames = len(built), header.window.length
    imu = np.stack([r["imu"] for _, r in built])
    per_frame: dict[str, np.ndarray] = {
        "frame_index": np.broadcast_to(np.arange(frames), (count, frames)),
        "timestamp": np.broadcast_to(np.arange(frames) / header.sample_rate_hz, (count, frames)),
        **{name: imu[..., i] for i, name in enumerate(IMU_CHANNELS)},
    }
    if recording.header.torso and report.torso_dropped is None:
        sternum = np.stack([r["torso"] for _, r in built])
        per_frame.update({name: sternum[..., i] for i, name in enumerate(TORSO_CHANNELS)})
        if report.torso_rotation == "kept":
            rotation = np.stack([r["torso_quat"] for _, r in built])
            per_frame.update({name: rotation[..., i] for i, name in enumerate(TORSO_QUAT_COLUMNS)})
    for name in MARKERS:
        positions = np.stack([r["markers"][name] for _, r in built])
        per_frame.update({f"{name}_{axis}": positions[..., i] for i, axis in enumerate(AXES)})
    targets = np.stack([r["target"] for _, r in built])
    split = config.split or header.split
    per_episode = {
        "episode_index": np.arange(count),
        "split": np.array([split] * count, dtype=object),
        "participant": np.array([header.participant.name] * count, dtype=object),
        "session": np.array([e.block for e, _ in built], dtype=np.int32),
        "target_cell": np.array([r["cell"] for _, r in built], dtype=object),
        "onset_s": np.array([r["onset_s"] for _, r in built]),
        "motion_end_s": np.array([r["end_s"] for _, r in built]),
        **{f"target_{axis}": targets[:, i] for i, axis in enumerate(AXES)},
    }
    meta = DatasetMeta(
        sample_rate_hz=header.sample_rate_hz, episode_length=frames, participants=(header.participant,),
        board=header.board, splits={split: count},
        source={"kind": "recording", "imureach_version": imureach.__version__, "recording": recording.folder.name,
                "protocol": header.protocol, "mocap": [t.source for t in takes], "clocks": report.clocks,
                "episodes": config.episodes, "anchor": config.anchor, "rejected": report.rejected,
                "moved": report.moved,
                "windows": [{"segment": e.segment, "start_counter": r["start_counter"]} for e, r in built],
                "labels": "onset_s and motion_end_s from the wrist marker's speed; target = wrist at the last frame",
                **_torso_source(recording, config, report)},
    )
    return Dataset.from_arrays(meta, per_frame, per_episode)


def _torso_source(recording: Recording, config: BuildConfig, report: BuildReport) -> dict:
    """What dataset.json's source says of the torso band: nothing for a two-band recording (its
    dataset.json stays as it was), else whether it was kept, the gaps filled, and why it was dropped."""
    if not recording.header.torso:
        return {}
    torso = {"kept": report.torso_dropped is None, "max_gap_filled_s": config.max_torso_gap_s,
             "gaps": config.torso_gaps, "dropped": report.torso_dropped}
    if report.torso_rotation is not None:  # a take tracked the torso: whether its rotation was kept
        torso["rotation"] = report.torso_rotation
    return {"torso": torso}
