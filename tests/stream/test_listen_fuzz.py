"""The listener against hostile input: every message, however built, is skipped and counted or
used; decoding, ``describe`` and the ``--json`` rendering never raise."""

from __future__ import annotations

import json
import socket
import threading
import time

import msgpack
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imureach.cli import main
from imureach.stream.listen import Listener, json_line
from imureach.stream.wire import MSGPACK_SUFFIX, PREDICTION_TOPIC, STATUS_TOPIC
from tests.stream.hostile import FIELDS, GOOD, WRONG_VALUES, corpus

pytestmark = pytest.mark.hostile("malformed robot messages")

_SCALARS = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=12)
JSON_VALUES = st.recursive(_SCALARS, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.sampled_from(FIELDS) | st.text(max_size=6), inner, max_size=4),
                           max_leaves=16)
_PACKED_SCALARS = (st.none() | st.booleans() | st.integers(-(2**63), 2**64 - 1) | st.floats() | st.text(max_size=12)
                   | st.binary(max_size=12) | st.builds(msgpack.ExtType, st.integers(0, 127), st.binary(max_size=6)))
MSGPACK_VALUES = st.recursive(_PACKED_SCALARS, lambda inner: st.lists(inner, max_size=4)
                              | st.dictionaries(st.sampled_from(FIELDS) | st.text(max_size=6) | st.binary(max_size=6),
                                                inner, max_size=4),
                              max_leaves=16)


def almost_good(values):
    """The good prediction with some fields replaced by anything (often a hand-picked wrong value)."""
    wrong = values | st.sampled_from(WRONG_VALUES)
    return st.fixed_dictionaries({}, optional={field: wrong for field in FIELDS}).map(lambda d: {**GOOD, **d})


@st.composite
def multiparts(draw) -> list[bytes]:
    topic = draw(st.sampled_from((PREDICTION_TOPIC,) * 4 + (STATUS_TOPIC, PREDICTION_TOPIC + b"2")))
    how = draw(st.sampled_from(("json", "msgpack", "raw")))
    if how == "json":
        parts = [topic, json.dumps(draw(almost_good(JSON_VALUES) | JSON_VALUES)).encode()]
    elif how == "msgpack":
        parts = [topic + MSGPACK_SUFFIX, msgpack.packb(draw(almost_good(MSGPACK_VALUES) | MSGPACK_VALUES))]
    else:
        parts = [topic + draw(st.sampled_from((b"", MSGPACK_SUFFIX))), draw(st.binary(max_size=80))]
    return parts + draw(st.lists(st.binary(max_size=4), max_size=1))  # now and then a frame too many


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def handled(listener: Listener, parts: list[bytes]) -> dict | None:
    """What `imureach listen` does with one message: decode, describe, render as JSON."""
    message = listener.accept(parts)
    if message is not None:
        line = listener.describe(message)
        assert line is None or isinstance(line, str)
        rendered = json_line(message)
        assert rendered is None or isinstance(rendered, str)
    return message


@pytest.fixture()
def listener():
    listener = Listener(f"tcp://127.0.0.1:{free_port()}")  # nobody publishes: messages are fed directly
    yield listener
    listener.close()


def test_every_hostile_message_is_skipped_and_counted_or_used(listener: Listener) -> None:
    cases = corpus()
    used = [kind for kind, parts in cases if handled(listener, parts) is not None]
    assert len(used) + listener.undecodable == len(cases)
    assert {"non_dict_top", "bad_frames"}.isdisjoint(used)  # all of these skipped
    # nesting deeper than the decoders go is skipped; a prediction with a deep field it does not read is kept
    assert listener.accept(cases[0][1]) is None and listener.accept([PREDICTION_TOPIC, b'{"a":' * 50_000]) is None
    assert listener.accept([PREDICTION_TOPIC + MSGPACK_SUFFIX, b"\x91" * 100_000 + b"\xc0"]) is None
    assert "deep_msgpack" in used
    assert {"status", "bytes_ext", "huge", "nan_inf", "wrong_field"} <= set(used)


def test_describe_reads_only_well_typed_fields(listener: Listener) -> None:
    assert listener.describe({**GOOD, "reach_s": 0.5}) == "reach 0  0.50 s  target C3 (+0.150, -0.050, +0.100) m"
    assert listener.describe({**GOOD, "flags": ["onset"]}) == "reach 0: motion onset"
    for field, wrong in (("reach_s", float("inf")), ("reach_s", "0.5"), ("flags", "onset"), ("reach", 1.5),
                         ("reach", 10**400), ("target_cell", ["C3"]), ("flags", [b"onset"]), ("stops", True),
                         ("stops", -1), ("stops", 1.0), ("stops", 10**400), ("stops", "2")):
        assert listener.describe({**GOOD, field: wrong}) is None, field
    for target in ([float("nan"), 0, 0], [10**400, 0, 0], [0.1] * 250_000, "C3", [[0.1, 0.2, 0.3]]):
        assert listener.describe({**GOOD, "target_m": target}) is None
    assert listener.targets_ignored == 5
    status = {"topic": "status", "state": "waiting", "waiting_for": "serial:/dev/x to open", "quiet_s": 3.2}
    assert listener.describe(status) == "stream waiting: serial:/dev/x to open (3 s without samples)"
    assert listener.describe({"topic": "status", "state": b"x", "quiet_s": float("nan")}) == "stream ?: ?"


def test_the_json_rendering_writes_what_json_lacks_as_text() -> None:
    assert json.loads(json_line({"a": b"\x00", "b": msgpack.ExtType(3, b"z"), b"key": 1})) == \
        {"a": "b'\\x00'", "b": [3, "b'z'"]}  # ExtType is a tuple
    nested = []
    for _ in range(5000):
        nested = [nested]
    assert json_line({"a": nested}) is None


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                   HealthCheck.too_slow])
@given(st.lists(multiparts(), min_size=1, max_size=8))
def test_random_messages_never_raise_and_are_all_counted(listener: Listener, batch: list[list[bytes]]) -> None:
    before = listener.undecodable
    used = sum(handled(listener, parts) is not None for parts in batch)
    assert used + listener.undecodable - before == len(batch)


def test_the_listener_reads_the_corpus_over_loopback() -> None:
    import zmq

    address = f"tcp://127.0.0.1:{free_port()}"
    publisher = zmq.Context.instance().socket(zmq.PUB)
    publisher.setsockopt(zmq.LINGER, 0)
    publisher.setsockopt(zmq.SNDHWM, 0)  # nothing dropped: every message must be accounted for
    publisher.bind(address)
    listener = Listener(address)
    cases = [parts for _, parts in corpus()]
    subscribed = [p for p in cases if p[0].startswith((PREDICTION_TOPIC, STATUS_TOPIC))]
    last = {**GOOD, "seq": 987_654_321}  # sent after the corpus: everything before it has arrived
    sender = threading.Thread(target=lambda: [publisher.send_multipart(p) for p in cases + [[PREDICTION_TOPIC,
                                                                                           json.dumps(last).encode()]]])
    received = []
    try:
        time.sleep(0.3)  # the subscription reaches the publisher
        sender.start()
        for message in listener.messages(timeout_s=10.0):
            listener.describe(message)
            json_line(message)
            received.append(message)
            if message == last:
                break
    finally:
        sender.join()
        listener.close()
        publisher.close()
    assert received[-1] == last
    assert len(received) + listener.undecodable == len(subscribed) + 1


def test_listen_prints_what_it_can_and_counts_the_rest(capsys: pytest.CaptureFixture) -> None:
    import zmq

    address = f"tcp://127.0.0.1:{free_port()}"
    publisher = zmq.Context.instance().socket(zmq.PUB)
    publisher.setsockopt(zmq.LINGER, 0)
    publisher.bind(address)
    stop = threading.Event()
    bad = [[PREDICTION_TOPIC, b"[" * 100_000],
           [PREDICTION_TOPIC + MSGPACK_SUFFIX, msgpack.packb({**GOOD, "flags": b""})]]
    with_bytes = [PREDICTION_TOPIC + MSGPACK_SUFFIX, msgpack.packb({**GOOD, "extra": b"\x01"})]

    def publish() -> None:
        while not stop.is_set():  # until the listener has subscribed and taken its two predictions
            for parts in bad + [with_bytes]:
                publisher.send_multipart(parts)
            stop.wait(0.05)

    sender = threading.Thread(target=publish)
    sender.start()
    try:
        assert main(["listen", "--sub", address, "--json", "--count", "2"]) == 0
    finally:
        stop.set()
        sender.join()
        publisher.close()
    printed = capsys.readouterr()
    lines = printed.out.splitlines()
    assert len(lines) == 2 and json.loads(lines[0])["extra"] == "b'\\x01'"
    assert "listen stopped: 2 predictions, skipped " in printed.err and " undecodable" in printed.err
