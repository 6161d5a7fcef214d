"""Hostile and damaged ZeroMQ messages for the listener and the live robot: a fixed corpus of the
worst cases, and a seeded generator of random ones, each labelled with its kind.

Shared by the fuzz tests (tests/stream/test_listen_fuzz.py, tests/robot/test_live_fuzz.py) and
the longer fuzz benchmark (benchmarks/bench_fuzz.py).
"""

from __future__ import annotations

import json
import random

import msgpack

from imureach.stream.wire import COUNTERS_TOPIC, MSGPACK_SUFFIX, PREDICTION_TOPIC, STATUS_TOPIC

PREDICTION_MSGPACK = PREDICTION_TOPIC + MSGPACK_SUFFIX
STATUS_MSGPACK = STATUS_TOPIC + MSGPACK_SUFFIX
# every field the robot or the listener reads, and those a status message has
FIELDS = ("schema", "seq", "flags", "target_m", "target_cell", "reach", "reach_s", "wrist_m", "unix_time_s",
          "published_s", "received_s", "topic", "state", "waiting_for", "quiet_s", "target_distribution")
GOOD = {"schema": "imureach.prediction/1", "seq": 1, "device_time_s": None, "received_s": 1.0, "published_s": 1.001,
        "unix_time_s": 1.7e9, "wrist_m": [0.1, -0.2, 0.0], "target_m": [0.15, -0.05, 0.1], "target_cell": "C3",
        "reach": 0, "reach_s": 0.5, "compute_ms": 0.4, "flags": ["moving"]}
MEGABYTE_TARGET = [0.1] * 250_000  # about 1 MB as JSON


def deep_list(depth: int, leaf=0):
    value = leaf
    for _ in range(depth):
        value = [value]
    return value


def _json(value) -> bytes:
    return json.dumps(value).encode()  # NaN and Infinity as Python writes them


def _deep_json(depth: int, key: str = "flags") -> bytes:
    return ('{"%s":' % key + "[" * depth + "]" * depth + "}").encode()


def _deep_msgpack(depth: int, key: str = "flags") -> bytes:
    return b"\x81" + msgpack.packb(key) + b"\x91" * depth + b"\xc0"


def corpus() -> list[tuple[str, list[bytes]]]:
    """(kind, multipart) of the worst cases found by hand; every one must be skipped or used."""
    p, pm, s = PREDICTION_TOPIC, PREDICTION_MSGPACK, STATUS_TOPIC
    cases = [
        ("deep_json", [p, b"[" * 100_000]),
        ("deep_json", [p, b'{"a":' * 50_000]),
        ("deep_json", [p, _deep_json(900)]),
        ("deep_json", [p, _deep_json(990, "target_m")]),
        ("deep_json", [s, _deep_json(900, "state")]),
        ("deep_msgpack", [pm, b"\x91" * 100_000 + b"\xc0"]),
        ("deep_msgpack", [pm, _deep_msgpack(1000)]),
        ("deep_msgpack", [pm, _deep_msgpack(1000, "extra")]),
        ("deep_msgpack", [STATUS_MSGPACK, _deep_msgpack(1000, "waiting_for")]),
        ("huge", [p, _json({**GOOD, "target_m": MEGABYTE_TARGET})]),
        ("huge", [pm, msgpack.packb({**GOOD, "target_m": MEGABYTE_TARGET})]),
        ("huge", [p, _json({**GOOD, "flags": ["x" * 1_000_000]})]),
        ("huge", [p, b'{"reach": ' + b"9" * 5000 + b"}"]),  # more digits than Python reads
        ("huge", [p, b'{"reach": ' + b"9" * 4000 + b"}"]),
        ("huge", [p, _json({**GOOD, "target_m": [10**400, 0, 0]})]),
        ("huge", [pm, msgpack.packb({**GOOD, "extra": b"\0" * 1_000_000})]),
        ("bytes_ext", [pm, msgpack.packb({**GOOD, "target_m": [b"\x00", 0, 0]})]),
        ("bytes_ext", [pm, msgpack.packb({**GOOD, "flags": [b"onset"]})]),
        ("bytes_ext", [pm, msgpack.packb({**GOOD, "extra": b"\xff\xfe"})]),
        ("bytes_ext", [pm, msgpack.packb({**GOOD, "extra": msgpack.ExtType(5, b"xyz")})]),
        ("bytes_ext", [pm, msgpack.packb({**GOOD, "reach": msgpack.Timestamp(1, 0)})]),
        ("bytes_ext", [pm, msgpack.packb({**GOOD, b"target_m": [0.1, 0.1, 0.1]})]),
        ("bytes_ext", [pm, msgpack.packb({**GOOD, "unix_time_s": b"now"})]),
        ("bytes_ext", [STATUS_MSGPACK, msgpack.packb({"state": b"waiting", "quiet_s": msgpack.ExtType(1, b"")})]),
        ("non_dict_top", [p, b"[1, 2]"]), ("non_dict_top", [p, b"null"]), ("non_dict_top", [p, b'"text"']),
        ("non_dict_top", [p, b"NaN"]), ("non_dict_top", [pm, msgpack.packb([GOOD])]),
        ("non_dict_top", [pm, msgpack.packb(3)]), ("non_dict_top", [s, b"17"]),
        ("nan_inf", [p, _json({**GOOD, "target_m": [float("nan"), 0, 0]})]),
        ("nan_inf", [p, _json({**GOOD, "target_m": [0, float("inf"), 0]})]),
        ("nan_inf", [p, _json({**GOOD, "reach_s": float("nan")})]),
        ("nan_inf", [p, _json({**GOOD, "reach_s": float("inf")})]),
        ("nan_inf", [p, _json({**GOOD, "reach_s": -float("inf"), "flags": []})]),
        ("nan_inf", [p, _json({**GOOD, "reach": float("nan")})]),
        ("nan_inf", [p, _json({**GOOD, "unix_time_s": float("nan")})]),
        ("nan_inf", [p, b'{"target_m": [1e999, 0, 0], "reach_s": -1e999}']),
        ("nan_inf", [s, _json({"state": "waiting", "quiet_s": float("inf")})]),
        ("bad_frames", [p]), ("bad_frames", [p, b"{}", b"{}"]), ("bad_frames", [b"", b"{}"]),
        ("bad_frames", [p + b"X", _json(GOOD)]), ("bad_frames", [p, b"{not json"]),
        ("bad_frames", [p, b"\xff\xfe"]), ("bad_frames", [pm, b"\xc1"]), ("bad_frames", [pm, _json(GOOD)]),
        ("bad_frames", [p, msgpack.packb(GOOD)]), ("bad_frames", [pm, b"\xdd\xff\xff\xff\xff"]),
        ("bad_frames", [p, b""]), ("bad_frames", [pm, b""]),
        ("status", [s, _json({"schema": "imureach.status/1", "state": "waiting", "waiting_for": "x", "quiet_s": 3})]),
        ("status", [STATUS_MSGPACK, msgpack.packb({"state": 1, "waiting_for": None})]),
        ("status", [s, _json({"topic": "prediction", "target_m": [0.1, 0.1, 0.1]})]),
        ("counters_topic", [COUNTERS_TOPIC, _json({"samples_in": 1})]),
    ]
    for field in FIELDS:  # every field, every wrong type
        for wrong in WRONG_VALUES:
            cases.append(("wrong_field", [p, _json({**GOOD, field: wrong})]))
            cases.append(("wrong_field", [pm, msgpack.packb({**GOOD, field: wrong})]))
    return cases


WRONG_VALUES = (None, True, False, 0, -1, 2**63 - 1, -(2**63), 1.5, -0.0, 1e308, "", "onset", "x" * 300, [],
                ["onset"], [["onset"]], [[0.1, 0.2, 0.3]], [0.1, 0.2], [0.1, 0.2, 0.3, 0.4], ["0.1", "0.2", "0.3"],
                [True, False, True], [None, None, None], {}, {"onset": True}, {"x": 0.1, "y": 0.2, "z": 0.3},
                ["onset"] * 10_000, deep_list(200), deep_list(200, "onset"))


def _random_value(rng: random.Random, depth: int, binary: bool):
    """A random JSON (or, with ``binary``, msgpack) value: scalars of every kind, nested a little."""
    choice = rng.randrange(12 if depth < 4 else 8)
    if choice == 0:
        return None
    if choice == 1:
        return rng.random() < 0.5
    if choice == 2:
        return rng.choice((0, 1, -1, 2**31, -(2**31) - 1, 2**62, rng.randrange(-10**6, 10**6)))
    if choice == 3:
        return rng.choice((float("nan"), float("inf"), -float("inf"), 1e308, -1e-308, rng.uniform(-5, 5)))
    if choice == 4:
        return "".join(rng.choice("onsetmvgh\0\u00e9\ud7ff ") for _ in range(rng.randrange(12)))
    if choice == 5:
        return rng.choice(("onset", "moving", "C3", "", "stale"))
    if choice in (6, 7):
        if binary and rng.random() < 0.5:
            return rng.choice((rng.randbytes(rng.randrange(8)), msgpack.ExtType(rng.randrange(128), rng.randbytes(3))))
        return [rng.uniform(-1, 1) for _ in range(3)]
    if choice in (8, 9):
        return [_random_value(rng, depth + 1, binary) for _ in range(rng.randrange(5))]
    keys = FIELDS if rng.random() < 0.5 else ("a", "", "\0", "flags")
    return {rng.choice(keys): _random_value(rng, depth + 1, binary) for _ in range(rng.randrange(5))}


def random_message(rng: random.Random) -> tuple[str, list[bytes]]:
    """(kind, multipart): a random message, mostly on the prediction topic, often almost right."""
    kind = rng.choice(("json_fields", "msgpack_fields", "json_random", "msgpack_random", "raw_bytes", "mutated"))
    binary = kind.startswith("msgpack")
    topic = rng.choice((PREDICTION_TOPIC,) * 6 + (STATUS_TOPIC, COUNTERS_TOPIC, PREDICTION_TOPIC + b"x"))
    if kind.endswith("fields"):
        value = {**GOOD, **{rng.choice(FIELDS): _random_value(rng, 1, binary) for _ in range(rng.randrange(1, 4))}}
    elif kind.endswith("random"):
        value = _random_value(rng, 0, binary)
    elif kind == "raw_bytes":
        return kind, [rng.choice((topic, topic + MSGPACK_SUFFIX)), rng.randbytes(rng.randrange(64))]
    else:  # a good message with a few bytes changed, dropped or repeated
        payload = bytearray(_json(GOOD) if rng.random() < 0.5 else msgpack.packb(GOOD))
        for _ in range(rng.randrange(1, 4)):
            at = rng.randrange(len(payload))
            payload[at:at + 1] = rng.choice((b"", bytes([rng.randrange(256)]), payload[at:at + 1] * 2))
        return kind, [topic + (MSGPACK_SUFFIX if payload[:1] != b"{" else b""), bytes(payload)]
    if binary:
        return kind, [topic + MSGPACK_SUFFIX, msgpack.packb(value)]
    return kind, [topic, _json(value)]
