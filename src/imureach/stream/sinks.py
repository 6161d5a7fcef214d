"""Where predictions go: ZeroMQ PUB, JSON lines, and a Lab Streaming Layer outlet.

No sink may stall the loop: ZeroMQ sends without blocking (a slow subscriber loses messages,
counted), files are line-buffered text, LSL pushes into its own buffer.
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path
from typing import Protocol, TextIO

from imureach.errors import InputError
from imureach.stream.message import encode

DEFAULT_PUB = "tcp://127.0.0.1:5556"
PREDICTION_TOPIC = b"imureach.prediction"
COUNTERS_TOPIC = b"imureach.counters"
STATUS_TOPIC = b"imureach.status"  # while no samples arrive: what the stream waits for (docs/streaming.md)


class Sink(Protocol):
    counters: Counter[str]

    def publish(self, message: dict) -> None: ...

    def publish_counters(self, counters: dict[str, int]) -> None: ...

    def publish_status(self, status: dict) -> None: ...

    def close(self) -> None: ...


MSGPACK_SUFFIX = b".msgpack"  # topic suffix of msgpack payloads; JSON topics have none


def _msgpack():
    try:
        import msgpack
    except ImportError:
        raise InputError("msgpack encoding needs the msgpack package: pip install msgpack") from None
    return msgpack


class ZmqSink:
    """PUB socket; two frames per message: the topic, then the payload (JSON, or msgpack with the
    topic suffix ``.msgpack``)."""

    def __init__(self, address: str = DEFAULT_PUB, high_water_mark: int = 1000, encoding: str = "json") -> None:
        import zmq

        if encoding not in ("json", "msgpack"):
            raise InputError(f"zmq sink encoding must be 'json' or 'msgpack', got {encoding!r}")
        self._pack = _msgpack().packb if encoding == "msgpack" else encode
        self._suffix = MSGPACK_SUFFIX if encoding == "msgpack" else b""

        self._zmq = zmq
        self.counters: Counter[str] = Counter()
        self.context = zmq.Context.instance()
        self.socket = self.context.socket(zmq.PUB)
        self.socket.setsockopt(zmq.SNDHWM, high_water_mark)  # per subscriber; beyond it PUB drops
        self.socket.setsockopt(zmq.LINGER, 0)
        try:
            self.socket.bind(address)
        except zmq.ZMQError as error:
            self.socket.close()
            raise InputError(f"cannot publish on {address}: {error}; choose another with --sink zmq:ADDRESS") from None
        self.address = address

    def _send(self, topic: bytes, payload: bytes) -> None:
        try:
            self.socket.send_multipart([topic, payload], flags=self._zmq.NOBLOCK)
        except self._zmq.Again:
            self.counters["zmq_dropped"] += 1

    def publish(self, message: dict) -> None:
        self._send(PREDICTION_TOPIC + self._suffix, self._pack(message))

    def publish_counters(self, counters: dict[str, int]) -> None:
        self._send(COUNTERS_TOPIC + self._suffix, self._pack(counters))

    def publish_status(self, status: dict) -> None:
        self._send(STATUS_TOPIC + self._suffix, self._pack(status))

    def close(self) -> None:
        self.socket.close()


class JsonLinesSink:
    """One JSON object per line, to stdout or a file (appended, flushed per line)."""

    def __init__(self, path: Path | None = None, stream: TextIO | None = None) -> None:
        self.counters: Counter[str] = Counter()
        self._own = path is not None
        self.stream = open(path, "a", buffering=1) if path is not None else (stream or sys.stdout)

    def publish(self, message: dict) -> None:
        self.stream.write(encode(message).decode() + "\n")
        self.stream.flush()

    def publish_counters(self, counters: dict[str, int]) -> None:
        pass  # counters reach a file user through the summary at exit

    def publish_status(self, status: dict) -> None:
        self.publish(status)  # a line of its own schema, imureach.status/1

    def close(self) -> None:
        if self._own:
            self.stream.close()


class LslSink:
    """A Lab Streaming Layer outlet of 7 float channels: wrist xyz, target xyz (NaN before a
    window is full), reach time; where ``pylsl`` is installed."""

    def __init__(self, name: str = "imureach") -> None:
        try:
            import pylsl
        except ImportError:
            raise InputError("the lsl sink needs pylsl: pip install pylsl") from None
        info = pylsl.StreamInfo(name, "Position", 7, pylsl.IRREGULAR_RATE, pylsl.cf_float32, f"{name}-predictions")
        self.outlet = pylsl.StreamOutlet(info)
        self.counters: Counter[str] = Counter()

    def publish(self, message: dict) -> None:
        nan3 = [float("nan")] * 3
        self.outlet.push_sample((message["wrist_m"] or nan3) + (message["target_m"] or nan3) + [message["reach_s"]])

    def publish_counters(self, counters: dict[str, int]) -> None:
        pass

    def publish_status(self, status: dict) -> None:
        pass  # an irregular-rate outlet: silence is the outage

    def close(self) -> None:
        del self.outlet


def make_sink(spec: str) -> Sink:
    """``zmq`` / ``zmq:ADDRESS`` (JSON), ``zmq+msgpack[:ADDRESS]``, ``jsonl`` (stdout) / ``jsonl:FILE``, ``lsl``."""
    kind, _, argument = spec.partition(":")
    if kind in ("zmq", "zmq+msgpack"):
        return ZmqSink(argument or DEFAULT_PUB, encoding="msgpack" if kind == "zmq+msgpack" else "json")
    if kind == "jsonl":
        return JsonLinesSink(Path(argument) if argument else None)
    if kind == "lsl":
        return LslSink(argument or "imureach")
    raise InputError(f"unknown sink {spec!r}: use zmq[:ADDRESS], zmq+msgpack[:ADDRESS], jsonl[:FILE] or lsl")
