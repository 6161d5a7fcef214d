"""A ZeroMQ subscriber to the prediction stream, and a one-line rendering of each message.

Whatever arrives is untrusted: a payload may be damaged, hostile, nested thousands deep, or hold
values of any type. Decoding and every field read here never raise; what cannot be used is
skipped and counted.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path

from imureach.stream.wire import COUNTERS_TOPIC, PREDICTION_TOPIC, STATUS_TOPIC, decode, subscriber

MAX_REACH = 2**31  # a reach number beyond this is corruption, not a long session
MAX_FLAGS = 16
MAX_TEXT = 64  # characters of a flag or a cell
MAX_SHOWN = 200  # characters of a status text shown


def real(value) -> float | None:
    """``value`` as a finite float if it is a JSON number (not a bool), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        number = float(value)
    except OverflowError:  # an integer of hundreds of digits
        return None
    return number if math.isfinite(number) else None


def point(value) -> list[float] | None:
    """Three finite numbers (a position, m) as floats; None for anything else (checked in O(1))."""
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        return None
    xyz = [real(v) for v in value]
    return None if None in xyz else xyz


def prediction_problem(message: dict) -> str | None:
    """Why a prediction's fields cannot be read ("flags", "reach", "reach_s", "target_cell", "stops", "topic"),
    or None. A missing or null field is allowed (older publishers); ``target_m`` is judged by its
    reader, as a prediction may carry an unusable target and still be one."""
    if "topic" in message:
        return "topic"  # not a field of the schema: it would pass for a counters or status message
    flags = message.get("flags")
    if flags is not None and (not isinstance(flags, list) or len(flags) > MAX_FLAGS
                              or not all(isinstance(f, str) and len(f) <= MAX_TEXT for f in flags)):
        return "flags"
    reach = message.get("reach")
    if reach is not None and (isinstance(reach, bool) or not isinstance(reach, int) or abs(reach) > MAX_REACH):
        return "reach"
    reach_s = message.get("reach_s")
    if reach_s is not None and (real(reach_s) is None or abs(reach_s) > 1e9):
        return "reach_s"
    cell = message.get("target_cell")
    if cell is not None and (not isinstance(cell, str) or len(cell) > MAX_TEXT):
        return "target_cell"
    stops = message.get("stops")
    if stops is not None and (isinstance(stops, bool) or not isinstance(stops, int) or not 0 <= stops <= MAX_REACH):
        return "stops"
    return None


class Listener:
    def __init__(self, address: str, truth: Path | None = None, counters: bool = False) -> None:
        import zmq

        self._zmq = zmq
        topics = (PREDICTION_TOPIC, STATUS_TOPIC) + ((COUNTERS_TOPIC,) if counters else ())
        self.socket = subscriber(address, topics)
        self.truth_path = truth
        # messages skipped: not a topic of ours and an object, or a prediction with unreadable fields
        self.undecodable = 0
        self.targets_ignored = 0  # predictions described without their target (not three finite numbers)
        self._truth: list[dict] = []
        self._truth_offset = 0

    def messages(self, timeout_s: float | None = None) -> Iterator[dict]:
        """Decoded messages as they arrive (a counters or status message has ``"topic":
        "counters"`` or ``"status"``); ends after ``timeout_s`` without one. Undecodable ones are
        skipped and counted."""
        poller = self._zmq.Poller()
        poller.register(self.socket, self._zmq.POLLIN)
        while True:
            if not poller.poll(None if timeout_s is None else timeout_s * 1000):
                return
            message = self.accept(self.socket.recv_multipart())
            if message is not None:
                yield message

    def accept(self, parts: list[bytes]) -> dict | None:
        """The message of one received multipart, or None (counted in ``undecodable``)."""
        decoded = decode(parts)
        if decoded is None or (decoded[0] == "prediction" and prediction_problem(decoded[1]) is not None):
            self.undecodable += 1
            return None
        kind, message = decoded
        return message if kind == "prediction" else {**message, "topic": kind}

    def truth_for(self, message: dict) -> dict | None:
        """The simulated reach this prediction belongs to, from the device's truth file."""
        if self.truth_path is None:
            return None
        times = [real(message.get(k)) for k in ("unix_time_s", "published_s", "received_s")]
        if None in times:
            return None
        self._read_truth()
        sent = times[0] - (times[1] - times[2])
        started = [r for r in self._truth if r["start_unix_s"] - 0.5 <= sent]
        return started[-1] if started else None

    def _read_truth(self) -> None:
        if not self.truth_path.exists() or self.truth_path.stat().st_size <= self._truth_offset:
            return  # nothing new: no need to open the file for every printed line
        with open(self.truth_path, "rb") as file:
            file.seek(self._truth_offset)
            for line in file:
                if not line.endswith(b"\n"):
                    break  # the device is still writing this line
                self._truth_offset += len(line)
                record = _truth_record(line)
                if record is not None:
                    self._truth.append(record)

    def describe(self, message: dict, every: int = 6) -> str | None:
        """A line for an onset, for every n-th prediction of a reach and for a status message;
        None for the others. Any dict may come in: unreadable fields give None, never an error."""
        topic = message.get("topic")
        if topic == "status":
            return describe_status(message)
        if topic is not None or prediction_problem(message) is not None:
            return None
        flags, reach = message.get("flags") or [], message.get("reach")
        if "onset" in flags:
            return f"reach {reach}: motion onset"
        reach_s, raw_target = real(message.get("reach_s")), message.get("target_m")
        target = point(raw_target)
        if raw_target is not None and target is None:
            self.targets_ignored += 1
        if target is None or reach_s is None or round(reach_s * 60) % every:
            return None
        x, y, z = target
        line = f"reach {reach}  {reach_s:4.2f} s  target {message.get('target_cell') or '--':>2} " \
               f"({x:+.3f}, {y:+.3f}, {z:+.3f}) m"
        truth = self.truth_for(message)
        if truth is not None:
            error_mm = 1000 * math.dist(target, truth["final_wrist_m"])
            line += f"  true {truth['target_cell']}, error {error_mm:5.0f} mm"
        if set(flags) - {"moving"}:
            line += "  [" + ",".join(f for f in flags if f != "moving") + "]"
        return line

    def close(self) -> None:
        self.socket.close()


def _truth_record(line: bytes) -> dict | None:
    """One line of the device's truth file, if it has what describe uses."""
    try:
        record = json.loads(line)
    except (ValueError, RecursionError):
        return None
    if not isinstance(record, dict) or real(record.get("start_unix_s")) is None:
        return None
    final = point(record.get("final_wrist_m"))
    if final is None:
        return None
    return {**record, "final_wrist_m": final, "target_cell": str(record.get("target_cell"))[:MAX_TEXT]}


def describe_status(message: dict) -> str:
    """One line for a status message of the stream (docs/streaming.md), whatever its fields hold."""
    def text(key: str) -> str:
        value = message.get(key)
        return value[:MAX_SHOWN] if isinstance(value, str) else "?"

    quiet = real(message.get("quiet_s"))
    line = f"stream {text('state')}: {text('waiting_for')}"
    return line + (f" ({quiet:.0f} s without samples)" if quiet is not None else "")


def json_line(message: dict) -> str | None:
    """``message`` as one JSON line, bytes and other values JSON lacks written as text (keys that
    are not text left out); None if even that fails (nesting too deep to encode)."""
    try:
        return json.dumps(message, skipkeys=True, default=lambda value: repr(value)[:MAX_SHOWN])
    except (ValueError, TypeError, RecursionError):
        return None
