"""The wire: topics and encodings round trip over loopback, decode takes only the kinds asked
for, a publisher never blocks, and the default address is written in one place."""

from __future__ import annotations

import time
from pathlib import Path

import msgpack
import pytest
import zmq

from imureach.cli import build_parser
from imureach.robot.live import LiveConfig
from imureach.stream.wire import (
    COUNTERS_TOPIC,
    DEFAULT_ADDRESS,
    MAX_MESSAGE_BYTES,
    MSGPACK_SUFFIX,
    PREDICTION_TOPIC,
    STATE_TOPIC,
    STATUS_TOPIC,
    Publisher,
    decode,
    encode_json,
    subscriber,
)
from tests.stream.hostile import GOOD
from tests.stream.test_listen_fuzz import free_port

SRC = Path(__file__).parents[2] / "src" / "imureach"


def received(socket, count: int, timeout_s: float = 5.0) -> list[list[bytes]]:
    parts = []
    while len(parts) < count and socket.poll(timeout_s * 1000):
        parts.append(socket.recv_multipart())
    return parts


@pytest.mark.parametrize("encoding", ["json", "msgpack"])
def test_every_topic_round_trips_in_both_encodings(encoding: str) -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    publisher = Publisher(address, encoding)
    topics = (PREDICTION_TOPIC, COUNTERS_TOPIC, STATUS_TOPIC, STATE_TOPIC)
    sub = subscriber(address, topics)
    time.sleep(0.2)  # the subscription is in place
    sent = [GOOD, {"samples_in": 3}, {"schema": "imureach.status/1", "state": "waiting"}, {"time_s": 0.5}]
    try:
        for topic, message in zip(topics, sent):
            assert publisher.send(topic, message)
        parts = received(sub, len(sent))
    finally:
        publisher.close()
        sub.close()
    suffix = MSGPACK_SUFFIX if encoding == "msgpack" else b""
    assert [p[0] for p in parts] == [t + suffix for t in topics]
    everything = frozenset({"prediction", "counters", "status", "robot"})
    assert [decode(p, everything) for p in parts] == list(zip(("prediction", "counters", "status", "robot"), sent))


def test_json_payloads_are_compact_and_msgpack_ones_plain_maps() -> None:
    assert encode_json({"a": [1, 2.5], "b": None}) == b'{"a":[1,2.5],"b":null}'
    assert decode([PREDICTION_TOPIC + MSGPACK_SUFFIX, msgpack.packb(GOOD)]) == ("prediction", GOOD)


def test_decode_takes_only_the_kinds_asked_for() -> None:
    state = [STATE_TOPIC, encode_json({"time_s": 0.5})]
    assert decode(state) is None  # the stream's readers never take the robot's state for a prediction
    assert decode(state, frozenset({"robot"})) == ("robot", {"time_s": 0.5})
    assert decode([PREDICTION_TOPIC, encode_json(GOOD)], frozenset({"robot"})) is None
    assert decode([b"imureach.predictions", encode_json(GOOD)]) is None  # a prefix is not a topic


def test_a_publisher_with_nobody_reading_never_blocks() -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    publisher = Publisher(address, high_water_mark=5)
    idle = subscriber(address, (PREDICTION_TOPIC,))
    idle.setsockopt(zmq.RCVHWM, 5)
    time.sleep(0.2)
    try:
        started = time.perf_counter()
        for _ in range(5000):
            publisher.send(PREDICTION_TOPIC, {**GOOD, "extra": "x" * 10_000})
        elapsed = time.perf_counter() - started
        kept = len(received(idle, 5000, timeout_s=0.5))
    finally:
        publisher.close()
        idle.close()
    assert elapsed < 5 and kept < 1000  # past the queues PUB drops: the sender never waits


@pytest.mark.hostile("malformed robot messages")
@pytest.mark.parametrize("topic", [PREDICTION_TOPIC, PREDICTION_TOPIC + MSGPACK_SUFFIX])
def test_a_payload_over_the_size_limit_is_skipped_undecoded(topic: bytes, monkeypatch) -> None:
    parsed = []
    monkeypatch.setattr("imureach.stream.wire.json.loads", parsed.append)
    monkeypatch.setattr(msgpack, "unpackb", parsed.append)
    assert decode([topic, b" " * (MAX_MESSAGE_BYTES + 1)]) is None
    assert parsed == []  # never handed to a parser
    assert decode([topic, b" " * MAX_MESSAGE_BYTES]) is None and len(parsed) == 1  # at the limit: parsed


def test_an_address_in_use_names_what_is_published_and_the_option() -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    first = Publisher(address)
    try:
        with pytest.raises(ValueError,
                           match=rf"cannot publish on {address}: .*; choose another with --sink zmq:ADDRESS"):
            Publisher(address)
        with pytest.raises(ValueError, match=rf"cannot publish the robot's state on {address}: .*; choose another "
                                             r"with --pub$"):
            Publisher(address, what="the robot's state", option="--pub")
        with pytest.raises(ValueError, match=r"zmq sink encoding must be 'json' or 'msgpack', got 'xml'"):
            Publisher(address, "xml")
    finally:
        first.close()


def test_the_default_address_is_written_once() -> None:
    parser = build_parser()
    assert parser.parse_args(["listen"]).sub == DEFAULT_ADDRESS == "tcp://127.0.0.1:5556"
    assert parser.parse_args(["robot"]).sub == DEFAULT_ADDRESS == LiveConfig().sub
    written = [path.relative_to(SRC).as_posix() for path in SRC.rglob("*.py") if "5556" in path.read_text()]
    assert written == ["stream/wire.py"]
