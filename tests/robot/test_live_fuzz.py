"""The live robot against hostile input, with its log on: no message stops the control loop, each
is counted once (malformed, a prediction, or the stream's status), and the log holds only what
the robot took, so one line stays small whatever arrived."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imureach.robot.live import LiveConfig, LiveRobot
from imureach.robot.panda import Panda
from imureach.robot.planner import RendezvousPlanner
from imureach.stream.wire import COUNTERS_TOPIC, PREDICTION_TOPIC, STATUS_TOPIC, decode
from tests.stream.hostile import GOOD, MEGABYTE_TARGET, corpus
from tests.stream.test_listen_fuzz import free_port, multiparts

pytestmark = pytest.mark.hostile("malformed robot messages")

MAX_LINE = 1024  # bytes: a state line is about 400


def _no_constant(name: str):
    raise AssertionError(f"{name} in the log: not JSON")


def log_lines(path: Path) -> list[str]:
    lines = path.read_text().splitlines()
    for line in lines:
        assert len(line) < MAX_LINE, line[:200]
        json.loads(line, parse_constant=_no_constant)
    return lines


def received_by_the_robot(cases: list[list[bytes]]) -> list[list[bytes]]:
    return [p for p in cases if not p[0].startswith(COUNTERS_TOPIC)]  # it does not subscribe to counters


def fed(robot: LiveRobot, batch: list[list[bytes]]) -> None:
    """One control cycle on ``batch``, handed to the listener as if received."""
    accept = robot.listener.accept
    robot.listener.messages = lambda timeout_s=None: (m for m in map(accept, batch) if m is not None)
    robot.cycle()


def counted(robot: LiveRobot) -> int:
    c = robot.counters
    return c["malformed"] + c["predictions"] + c["stream_status"]


@pytest.fixture(scope="module")
def panda() -> Panda:
    return Panda()


@pytest.fixture()
def robot(panda: Panda, tmp_path: Path):
    robot = LiveRobot(RendezvousPlanner(panda), LiveConfig(sub=f"tcp://127.0.0.1:{free_port()}",
                                                           log=tmp_path / "robot.jsonl"))
    yield robot
    robot.close()


def test_no_hostile_message_stops_the_robot_and_each_is_counted(robot: LiveRobot) -> None:
    cases = received_by_the_robot([parts for _, parts in corpus()])
    for parts in cases:
        fed(robot, [parts])
    fed(robot, cases)  # and all in one cycle
    assert counted(robot) == 2 * len(cases)
    statuses = [p for p in cases if (decode(p) or ("",))[0] == "status"]
    assert len(statuses) >= 5 and robot.counters["stream_status"] == 2 * len(statuses)
    lines = log_lines(robot.config.log)
    assert len(lines) == len(cases) + 1


def test_a_rejected_target_is_not_logged(robot: LiveRobot) -> None:
    fed(robot, [[PREDICTION_TOPIC, json.dumps(GOOD).encode()]])
    took = json.loads(log_lines(robot.config.log)[-1])
    assert took["target_m"] == GOOD["target_m"] and took["reach"] == 0
    fed(robot, [[PREDICTION_TOPIC, json.dumps({**GOOD, "reach": 1}).encode()]])  # the next reach, its onset unseen
    for target in (MEGABYTE_TARGET, "far away", [1e999, 0, 0], [10**400, 0, 0], [5.0, 0, 0]):
        fed(robot, [[PREDICTION_TOPIC, json.dumps({**GOOD, "target_m": target, "reach": 1}).encode()]])
        state = json.loads(log_lines(robot.config.log)[-1])
        assert state["target_m"] == GOOD["target_m"] and state["reach"] == 1  # the reach is read, the target not
    assert robot.counters["targets_ignored"] == 5


def test_a_megabyte_target_leaves_the_log_lines_small_over_loopback(panda: Panda, tmp_path: Path) -> None:
    import zmq

    address = f"tcp://127.0.0.1:{free_port()}"
    publisher = zmq.Context.instance().socket(zmq.PUB)
    publisher.setsockopt(zmq.LINGER, 0)
    publisher.bind(address)
    robot = LiveRobot(RendezvousPlanner(panda), LiveConfig(sub=address, log=tmp_path / "robot.jsonl"))
    good = json.dumps(GOOD).encode()
    huge = json.dumps({**GOOD, "target_m": MEGABYTE_TARGET}).encode()

    def publish() -> None:
        time.sleep(0.3)  # the subscription is in place
        publisher.send_multipart([PREDICTION_TOPIC, good])
        time.sleep(0.1)
        for _ in range(3):
            publisher.send_multipart([PREDICTION_TOPIC, huge])
        time.sleep(0.5)  # the robot logs 30 cycles after the huge targets
        robot.stop.set()

    sender = threading.Thread(target=publish)
    sender.start()
    try:
        counters = robot.run()
    finally:
        sender.join()
        robot.close()
        publisher.close()
    assert counters["predictions"] == 4 and counters["targets_ignored"] == 3
    lines = log_lines(tmp_path / "robot.jsonl")
    assert len(lines) == counters["cycles"] > 30
    assert (tmp_path / "robot.jsonl").stat().st_size < MAX_LINE * len(lines)
    np.testing.assert_allclose(json.loads(lines[-1])["target_m"], GOOD["target_m"])


def test_the_robot_takes_the_corpus_over_loopback_with_its_log(panda: Panda, tmp_path: Path) -> None:
    import zmq

    address = f"tcp://127.0.0.1:{free_port()}"
    publisher = zmq.Context.instance().socket(zmq.PUB)
    publisher.setsockopt(zmq.LINGER, 0)
    publisher.setsockopt(zmq.SNDHWM, 0)  # nothing dropped: every message must be accounted for
    publisher.bind(address)
    robot = LiveRobot(RendezvousPlanner(panda), LiveConfig(sub=address, log=tmp_path / "robot.jsonl"))
    cases = [parts for _, parts in corpus()]
    subscribed = [p for p in cases if p[0].startswith((PREDICTION_TOPIC, STATUS_TOPIC))]

    def publish() -> None:
        time.sleep(0.3)
        for parts in cases:
            publisher.send_multipart(parts)
        deadline = time.monotonic() + 20
        while counted(robot) < len(subscribed) and time.monotonic() < deadline:
            time.sleep(0.05)
        robot.stop.set()

    sender = threading.Thread(target=publish)
    sender.start()
    try:
        counters = robot.run()
    finally:
        sender.join()
        robot.close()
        publisher.close()
    assert counted(robot) == len(subscribed)
    assert counters["cycles"] == len(log_lines(tmp_path / "robot.jsonl"))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(st.lists(multiparts(), min_size=1, max_size=6))
def test_random_messages_never_stop_the_robot(robot: LiveRobot, batch: list[list[bytes]]) -> None:
    before = counted(robot)
    fed(robot, batch)
    assert counted(robot) - before == len(batch)
    line = robot.config.log.read_text().splitlines()[-1]
    assert len(line) < MAX_LINE
    json.loads(line, parse_constant=_no_constant)
