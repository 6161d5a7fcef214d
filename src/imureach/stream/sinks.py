"""Where predictions go: ZeroMQ PUB, JSON lines, a Lab Streaming Layer outlet, an MCAP file.

No sink may stall the loop: ZeroMQ sends without blocking (a slow subscriber loses messages,
counted), files are line-buffered text, LSL pushes into its own buffer, MCAP compresses a chunk
now and then (well under a millisecond).
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path
from typing import Protocol, TextIO

from imureach.data.board import Board
from imureach.errors import InputError
from imureach.ros.messages import unix_ns
from imureach.ros.writer import (
    PREDICTED_TARGET_TOPIC,
    PREDICTED_WRIST_TOPIC,
    McapLog,
    check_mcap_path,
    require_mcap,
)
from imureach.stream.sample import ImuSample
from imureach.stream.wire import (
    COUNTERS_TOPIC,
    DEFAULT_ADDRESS,
    HIGH_WATER_MARK,
    PREDICTION_TOPIC,
    STATUS_TOPIC,
    Publisher,
    encode_json,
)


class Sink(Protocol):
    """What the pipeline calls. A sink may also define ``publish_sample(sample, message)``: the
    pipeline then calls it, in place of ``publish``, with the sample the prediction came from."""

    counters: Counter[str]

    def publish(self, message: dict) -> None: ...

    def publish_counters(self, counters: dict[str, int]) -> None: ...

    def publish_status(self, status: dict) -> None: ...

    def close(self) -> None: ...


class ZmqSink:
    """A non-blocking PUB socket (``imureach.stream.wire.Publisher``): the prediction, counters
    and status topics, payloads in JSON or msgpack (topics ending ``.msgpack``)."""

    def __init__(self, address: str = DEFAULT_ADDRESS, high_water_mark: int = HIGH_WATER_MARK,
                 encoding: str = "json") -> None:
        self.counters: Counter[str] = Counter()
        self._publisher = Publisher(address, encoding, high_water_mark)
        self.address = address

    def _send(self, topic: bytes, message: dict) -> None:
        if not self._publisher.send(topic, message):
            self.counters["zmq_dropped"] += 1

    def publish(self, message: dict) -> None:
        self._send(PREDICTION_TOPIC, message)

    def publish_counters(self, counters: dict[str, int]) -> None:
        self._send(COUNTERS_TOPIC, counters)

    def publish_status(self, status: dict) -> None:
        self._send(STATUS_TOPIC, status)

    def close(self) -> None:
        self._publisher.close()


class JsonLinesSink:
    """One JSON object per line, to stdout or a file (appended, flushed per line)."""

    def __init__(self, path: Path | None = None, stream: TextIO | None = None) -> None:
        self.counters: Counter[str] = Counter()
        self._own = path is not None
        self.stream = open(path, "a", buffering=1) if path is not None else (stream or sys.stdout)

    def publish(self, message: dict) -> None:
        self.stream.write(encode_json(message).decode() + "\n")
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


class McapSink:
    """An MCAP file of ROS 2 messages (docs/ros.md): per predicted sample, both bands' Imu and
    MagneticField (the torso band's too, where the sample has it), the wrist estimate and the
    target (PointStamped, board frame) and the board's place in the world (/tf), all stamped with
    the message's ``unix_time_s``. Written in place, chunk by chunk: a finished chunk (32 KiB,
    under half a second of samples) reaches the file whole at once, so a kill loses at most the
    unfinished one and the index (``mcap recover`` rebuilds it); ``close`` writes the index."""

    CHUNK_BYTES = 32 * 1024

    def __init__(self, path: Path, board: Board | None = None) -> None:
        check_mcap_path(path, "--sink mcap")
        require_mcap()  # before the file is opened: a missing package must not truncate it
        self.counters: Counter[str] = Counter()
        self.address, self.board = str(path), board or Board()
        self._file = open(path, "wb")
        self._log = McapLog(self._file, chunk_size=self.CHUNK_BYTES)

    def publish_sample(self, sample: ImuSample, message: dict) -> None:
        self._log.sample(unix_ns(message["unix_time_s"]), sample.values, sample.torso)
        self.publish(message)
        self._file.flush()  # a chunk finished by this sample goes to the OS now (no call while none did)

    def publish(self, message: dict) -> None:
        stamp = unix_ns(message["unix_time_s"])
        self._log.transform(stamp, self.board)
        for topic, key in ((PREDICTED_WRIST_TOPIC, "wrist_m"), (PREDICTED_TARGET_TOPIC, "target_m")):
            if message[key] is not None:
                self._log.point(topic, stamp, message[key])

    def publish_counters(self, counters: dict[str, int]) -> None:
        pass  # counters reach a file user through the summary at exit

    def publish_status(self, status: dict) -> None:
        pass  # no sample, no message: the gap in the log is the outage

    def close(self) -> None:
        if not self._file.closed:
            self._log.finish()
            self._file.close()


def make_sink(spec: str, board: Board | None = None) -> Sink:
    """``zmq`` / ``zmq:ADDRESS`` (JSON), ``zmq+msgpack[:ADDRESS]``, ``jsonl`` (stdout) / ``jsonl:FILE``, ``lsl``,
    ``mcap:FILE`` (its /tf places ``board``, the model's: default the standard board)."""
    kind, _, argument = spec.partition(":")
    if kind in ("zmq", "zmq+msgpack"):
        return ZmqSink(argument or DEFAULT_ADDRESS, encoding="msgpack" if kind == "zmq+msgpack" else "json")
    if kind == "jsonl":
        return JsonLinesSink(Path(argument) if argument else None)
    if kind == "lsl":
        return LslSink(argument or "imureach")
    if kind == "mcap":
        if not argument:
            raise InputError("--sink mcap needs a file: mcap:FILE.mcap, e.g. mcap:stream.mcap")
        return McapSink(Path(argument), board)
    raise InputError(f"unknown sink {spec!r}: use zmq[:ADDRESS], zmq+msgpack[:ADDRESS], jsonl[:FILE], lsl "
                     "or mcap:FILE")
