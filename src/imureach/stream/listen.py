"""A ZeroMQ subscriber to the prediction stream, and a one-line rendering of each message."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from imureach.stream.sinks import (
    COUNTERS_TOPIC,
    MSGPACK_SUFFIX,
    PREDICTION_TOPIC,
    _msgpack,
)


def _decoded(parts: list[bytes]) -> dict | None:
    """The message of a (topic, payload) pair; None for anything else (another publisher's
    frames, a damaged payload)."""
    if len(parts) != 2:
        return None
    topic, payload = parts
    try:
        if topic.endswith(MSGPACK_SUFFIX):
            topic, message = topic[: -len(MSGPACK_SUFFIX)], _msgpack().unpackb(payload)
        else:
            message = json.loads(payload)
    except (ValueError, TypeError):  # JSON, UTF-8 and msgpack errors are ValueErrors
        return None
    if not isinstance(message, dict):
        return None
    return {"topic": "counters", **message} if topic == COUNTERS_TOPIC else message


class Listener:
    def __init__(self, address: str, truth: Path | None = None, counters: bool = False) -> None:
        import zmq

        self._zmq = zmq
        self.socket = zmq.Context.instance().socket(zmq.SUB)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.connect(address)
        self.socket.setsockopt(zmq.SUBSCRIBE, PREDICTION_TOPIC)
        if counters:
            self.socket.setsockopt(zmq.SUBSCRIBE, COUNTERS_TOPIC)
        self.truth_path = truth
        self.undecodable = 0  # messages skipped: not a topic and a JSON (or msgpack) object
        self._truth: list[dict] = []
        self._truth_offset = 0

    def messages(self, timeout_s: float | None = None) -> Iterator[dict]:
        """Decoded messages as they arrive (a counters message has ``"topic": "counters"``);
        ends after ``timeout_s`` without one. Undecodable ones are skipped and counted."""
        poller = self._zmq.Poller()
        poller.register(self.socket, self._zmq.POLLIN)
        while True:
            if not poller.poll(None if timeout_s is None else timeout_s * 1000):
                return
            message = _decoded(self.socket.recv_multipart())
            if message is None:
                self.undecodable += 1
                continue
            yield message

    def truth_for(self, message: dict) -> dict | None:
        """The simulated reach this prediction belongs to, from the device's truth file."""
        if self.truth_path is None:
            return None
        self._read_truth()
        sent = message["unix_time_s"] - (message["published_s"] - message["received_s"])
        started = [r for r in self._truth if r["start_unix_s"] - 0.5 <= sent]
        return started[-1] if started else None

    def _read_truth(self) -> None:
        if not self.truth_path.exists() or self.truth_path.stat().st_size <= self._truth_offset:
            return  # nothing new: no need to open the file for every printed line
        with open(self.truth_path) as file:
            file.seek(self._truth_offset)
            for line in file:
                if not line.endswith("\n"):
                    break  # the device is still writing this line
                self._truth.append(json.loads(line))
                self._truth_offset += len(line)

    def describe(self, message: dict, every: int = 6) -> str | None:
        """A line for an onset and for every n-th prediction of a reach; None for the others."""
        if message.get("topic") == "counters":
            return None
        flags = message["flags"]
        if "onset" in flags:
            return f"reach {message['reach']}: motion onset"
        target = message["target_m"]
        step = round(message["reach_s"] * 60)
        if target is None or step % every:
            return None
        x, y, z = target
        line = f"reach {message['reach']}  {message['reach_s']:4.2f} s  target {message['target_cell'] or '--':>2} " \
               f"({x:+.3f}, {y:+.3f}, {z:+.3f}) m"
        truth = self.truth_for(message)
        if truth is not None:
            error_mm = 1000 * float(np.linalg.norm(np.subtract(target, truth["final_wrist_m"])))
            line += f"  true {truth['target_cell']}, error {error_mm:5.0f} mm"
        if set(flags) - {"moving"}:
            line += "  [" + ",".join(f for f in flags if f != "moving") + "]"
        return line

    def close(self) -> None:
        self.socket.close()
