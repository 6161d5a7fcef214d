"""A recording folder: the device's continuous stream and the session's events, on disk as they happen.

```
REC/
  recording.json            what was recorded: participant, protocol, rate, plan, episode window
  stream/part-000000.parquet  the samples since the previous part (one part per finished episode);
                            with the torso band (recording.json's channels say so) its 9 channels too
  events.jsonl              one line per event: episode, reconnect, donning, interrupted, resumed
```

Nothing is lost on a crash: a part is written to a temporary file, synced and renamed before the
episode's event line is appended (and synced), so every episode on record has its samples on disk.
An interrupted session is resumed from its events; its samples since the last part are lost only
if the process was killed hard (a Ctrl-C writes them as a last part).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from imureach.atomic import write_file
from imureach.data.board import Board
from imureach.data.meta import Participant, check_sample_rate
from imureach.data.schema import IMU_CHANNELS, TORSO_CHANNELS, UNITS
from imureach.errors import InputError
from imureach.record.plan import Prompt, plan_from_json, plan_to_json
from imureach.textfile import read_text

FORMAT = "imureach.recording"
VERSION = 1
HEADER_FILE = "recording.json"
EVENTS_FILE = "events.jsonl"
STREAM_FOLDER = "stream"
RESTORE = "restore it from a copy (the files beside it are intact)"
NO_TORSO = np.full(len(TORSO_CHANNELS), np.nan, dtype=np.float32)  # a sample of a torso recording without it


@dataclass(frozen=True)
class EpisodeWindow:
    """Where an episode lies around its detected onset: the same window the streaming predictor uses."""

    pre_onset_s: float = 0.3
    length: int = 120  # frames: 2 s at 60 Hz

    def __post_init__(self) -> None:
        if self.pre_onset_s < 0 or self.length < 30:
            raise InputError("episode window: pre_onset_s must be >= 0 and length >= 30 frames")


@dataclass(frozen=True)
class RecordingHeader:
    participant: Participant
    protocol: str
    sample_rate_hz: float
    plan: tuple[Prompt, ...]
    window: EpisodeWindow = field(default_factory=EpisodeWindow)
    board: Board = field(default_factory=Board)
    split: str = "train"
    created_unix_s: float = 0.0
    torso: bool = False  # the band has a third IMU, on the sternum: its channels are recorded too

    def __post_init__(self) -> None:
        check_sample_rate(self.sample_rate_hz)

    @property
    def channels(self) -> tuple[str, ...]:
        """The recorded channels: the arm's 18, then the torso's 9 where it is worn."""
        return IMU_CHANNELS + (TORSO_CHANNELS if self.torso else ())

    def to_json(self) -> str:
        return json.dumps({
            "format": FORMAT, "version": VERSION, "created_unix_s": self.created_unix_s,
            "participant": asdict(self.participant), "protocol": self.protocol,
            "sample_rate_hz": self.sample_rate_hz, "channels": list(self.channels),
            "units": {k: UNITS[k] for k in ("gyro", "accel", "mag", "time")},
            "window": asdict(self.window), "board": asdict(self.board), "split": self.split,
            "plan": plan_to_json(list(self.plan)),
        }, indent=1) + "\n"

    @classmethod
    def from_json(cls, text: str, where: str) -> "RecordingHeader":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise InputError(f"{where}: not valid JSON ({error})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise InputError(f"{where}: not an imureach recording (expected \"format\": \"{FORMAT}\")")
        if data.get("version") != VERSION:
            raise InputError(f"{where}: recording version {data.get('version')!r}, this imureach reads {VERSION}")
        channels = data.get("channels")
        if channels not in (list(IMU_CHANNELS), list(IMU_CHANNELS + TORSO_CHANNELS)):
            raise InputError(f"{where}: channels differ from imureach's 18 IMU channels (27 with the torso band)")
        try:
            return cls(participant=Participant(**data["participant"]), protocol=str(data["protocol"]),
                       sample_rate_hz=float(data["sample_rate_hz"]),
                       plan=tuple(plan_from_json(data["plan"], where, Board(**data["board"]))),
                       window=EpisodeWindow(**data["window"]), board=Board(**data["board"]),
                       split=str(data["split"]), created_unix_s=float(data["created_unix_s"]),
                       torso=len(channels) > len(IMU_CHANNELS))
        except (KeyError, TypeError, ValueError) as error:
            raise InputError(f"{where}: missing or malformed field ({error}); restore recording.json from a copy "
                             "(the samples and events beside it are intact)") from None


@dataclass(frozen=True)
class StreamPart:
    """One part of the stream: (N,) sample counters (consecutive within a segment, gaps where
    samples were lost), host arrival times (s, Unix clock) and (N, 18) values in dataset units;
    in a recording with the torso band, its (N, 9) readings (TORSO_CHANNELS, NaN where a sample
    lacked them), else None."""

    segment: int  # a new segment starts at every (re)start and reconnect: counters restart there
    counter: np.ndarray
    host_unix_s: np.ndarray
    values: np.ndarray
    torso: np.ndarray | None = None


class RecordingWriter:
    """Appends samples and events to a recording folder; ``flush`` makes the buffered samples a part."""

    def __init__(self, folder: Path, header: RecordingHeader, resume: bool = False) -> None:
        self.folder = Path(folder)
        self.header = header
        (self.folder / STREAM_FOLDER).mkdir(parents=True, exist_ok=True)
        if not resume:
            write_file(self.folder / HEADER_FILE, lambda p: p.write_text(header.to_json()), sync=True)
        existing = sorted((self.folder / STREAM_FOLDER).glob("part-*.parquet"))
        self._next_part = int(existing[-1].stem.split("-")[1]) + 1 if existing else 0
        self.segment = 1 + max((_part_segment(p) for p in existing), default=-1)
        _drop_cut_line(self.folder / EVENTS_FILE)
        self._events = open(self.folder / EVENTS_FILE, "a")
        self._buffer: list[tuple[int, float, np.ndarray, np.ndarray | None]] = []
        self.counter = 0  # the next sample's counter in this segment

    def new_segment(self) -> None:
        """The sample counter restarts (after a reconnect): keep the two runs apart."""
        self.flush()
        self.segment += 1
        self.counter = 0

    def append(self, values: np.ndarray, host_unix_s: float, lost_before: int = 0,
               torso: np.ndarray | None = None) -> int:
        """Buffer one sample; returns its counter (lost samples before it are counted too).
        ``torso`` (9,) is kept where the header records the torso band (NaN where it is None)."""
        self.counter += lost_before
        if self.header.torso:
            torso = NO_TORSO if torso is None else np.asarray(torso, dtype=np.float32)
        self._buffer.append((self.counter, host_unix_s, np.asarray(values, dtype=np.float32),
                             torso if self.header.torso else None))
        self.counter += 1
        return self.counter - 1

    @property
    def buffered(self) -> int:
        """Samples appended since the last part."""
        return len(self._buffer)

    def flush(self) -> Path | None:
        """Write the buffered samples as the next part (synced); None when there were none."""
        if not self._buffer:
            return None
        buffer, self._buffer = self._buffer, []  # taken first: an interrupted write cannot write it twice
        counter = np.array([b[0] for b in buffer], dtype=np.int64)
        arrays = {"segment": pa.array(np.full(len(counter), self.segment, dtype=np.int32)),
                  "counter": pa.array(counter),
                  "host_unix_s": pa.array(np.array([b[1] for b in buffer], dtype=np.float64))}
        values = np.stack([b[2] for b in buffer])
        if self.header.torso:
            values = np.concatenate([values, np.stack([b[3] for b in buffer])], axis=1)
        arrays.update({name: pa.array(values[:, i]) for i, name in enumerate(self.header.channels)})
        path = self.folder / STREAM_FOLDER / f"part-{self._next_part:06d}.parquet"
        write_file(path, lambda p: pq.write_table(pa.table(arrays), p), sync=True)
        self._next_part += 1
        return path

    def log(self, event: str, **fields) -> None:
        """Append one event line and sync it, so it survives a crash."""
        self._events.write(json.dumps({"event": event, "unix_s": time.time(), **fields}) + "\n")
        self._events.flush()
        os.fsync(self._events.fileno())

    def close(self) -> None:
        self.flush()
        self._events.close()


def _drop_cut_line(path: Path) -> None:
    """A crash may have cut the last event line short: drop it before appending, so the next
    event starts a line of its own (what it said is lost with the crash either way)."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as handle:
            handle.truncate(data.rfind(b"\n") + 1)
            os.fsync(handle.fileno())


def _part_segment(path: Path) -> int:
    return int(pq.read_table(path, columns=["segment"]).column("segment")[0].as_py())


@dataclass(frozen=True)
class Recording:
    """A recording folder read back: header, events, and its stream parts."""

    folder: Path
    header: RecordingHeader
    events: tuple[dict, ...]
    parts: tuple[StreamPart, ...]

    def episodes(self) -> list[dict]:
        return [e for e in self.events if e["event"] == "episode"]

    def done_prompts(self) -> set[int]:
        return {int(e["prompt"]) for e in self.episodes()}

    def segments(self) -> dict[int, StreamPart]:
        """Each segment's parts joined into one stretch of samples."""
        joined: dict[int, list[StreamPart]] = {}
        for part in self.parts:
            joined.setdefault(part.segment, []).append(part)
        return {s: StreamPart(s, np.concatenate([p.counter for p in ps]), np.concatenate([p.host_unix_s for p in ps]),
                              np.concatenate([p.values for p in ps]), _joined_torso(ps)) for s, ps in joined.items()}


def _joined_torso(parts: list[StreamPart]) -> np.ndarray | None:
    """The parts' torso readings joined; None where any part has none (a two-band recording)."""
    if any(p.torso is None for p in parts):
        return None
    return np.concatenate([p.torso for p in parts])


def read_recording(folder: str | Path) -> Recording:
    folder = Path(folder)
    header_path = folder / HEADER_FILE
    if not header_path.is_file():
        raise FileNotFoundError(f"{header_path} not found: {folder} is not a recording "
                                "(make one with `imureach record --out DIR`)")
    header = RecordingHeader.from_json(read_text(header_path, RESTORE), str(header_path))
    events = _read_events(folder / EVENTS_FILE)
    parts = tuple(_read_part(p) for p in sorted((folder / STREAM_FOLDER).glob("part-*.parquet")))
    return Recording(folder, header, tuple(events), parts)


def _read_events(path: Path) -> list[dict]:
    if not path.exists():
        return []
    lines = read_text(path, RESTORE).splitlines()
    events = []
    for number, line in enumerate(lines, 1):
        try:
            event = json.loads(line)
        except json.JSONDecodeError:
            if number == len(lines):
                break  # a line cut short by a crash: everything before it is intact
            event = None
        if not _well_formed(event):
            raise InputError(f"{path}:{number}: not a JSON event line; the file was edited or damaged "
                             f"(remove or repair line {number})") from None
        events.append(event)
    return events


# what the build reads of each kind of event, as whole numbers (the cell as text)
_EVENT_FIELDS = {"episode": ("prompt", "block", "segment", "start_counter", "onset_counter"),
                 "donning": ("block", "segment", "counter")}


def _well_formed(event) -> bool:
    if not isinstance(event, dict) or not isinstance(event.get("event"), str):
        return False
    if event["event"] == "episode" and not isinstance(event.get("cell"), str):
        return False
    values = [event.get(key) for key in _EVENT_FIELDS.get(event["event"], ())]
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)


def _read_part(path: Path) -> StreamPart:
    table = pq.read_table(path)
    def stacked(names: tuple[str, ...]) -> np.ndarray:
        return np.stack([table.column(name).to_numpy() for name in names], axis=1).astype(np.float32)

    torso = stacked(TORSO_CHANNELS) if set(TORSO_CHANNELS) <= set(table.column_names) else None
    return StreamPart(int(table.column("segment")[0].as_py()), table.column("counter").to_numpy(),
                      table.column("host_unix_s").to_numpy(), stacked(IMU_CHANNELS), torso)
