"""Device -> predictor -> robot as three processes: `imureach device simulate`, `imureach stream`
and `imureach robot`, on a free local port, with a tiny trained model."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from imureach.robot.panda import Q_MAX, Q_MIN
from imureach.robot.planner import PlannerConfig


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _imureach(*args: str, **options) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "imureach.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **options)


def _wait_for(path: Path, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def _wait_for_line(process: subprocess.Popen, text: str) -> None:
    for line in process.stderr:
        if text in line:
            return
    raise AssertionError(f"the process ended before printing {text!r}")


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
    try:
        process.wait(timeout=30)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


@pytest.mark.slow
def test_device_predictor_and_robot_run_as_three_processes(saved_target_dir: Path, tmp_path: Path) -> None:
    address = f"tcp://127.0.0.1:{_free_port()}"
    link, truth, log = tmp_path / "device", tmp_path / "truth.jsonl", tmp_path / "robot.jsonl"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    robot = _imureach("robot", "--sub", address, "--log", str(log), env=env)
    # the stream loads its model meanwhile and waits for the band's port, which only appears once
    # the robot is subscribed: nothing is published before
    stream = _imureach("stream", "--source", f"serial:{link}", "--model", str(saved_target_dir),
                       "--sink", f"zmq:{address}", env=env)
    device = None
    try:
        _wait_for_line(robot, "robot planner on")
        device = _imureach("device", "simulate", "--link", str(link), "--reaches", "2", "--rest", "0.6",
                           "--truth", str(truth), env=env)
        device.wait(timeout=120)
        _wait_until_closer(robot, log)  # the robot keeps moving towards the last goal
        stream.send_signal(signal.SIGINT)
        robot.send_signal(signal.SIGTERM)  # both end at once: the band has ended, nothing more comes
        stream.wait(timeout=30)
        robot.wait(timeout=30)
    finally:  # whatever timed out, no process is left running
        for process in (stream, device, robot):
            if process is not None:
                _stop(process)
    assert robot.returncode == 0, robot.stderr.read()
    assert "robot stopped:" in robot.stderr.read()
    assert len(log.read_text().splitlines()) > 0, "the robot logged nothing"
    states = [json.loads(line) for line in log.read_text().splitlines()]
    assert states[-1]["predictions"] > 200  # the predictions of two reaches arrived
    q = np.array([s["q"] for s in states])
    dq = np.array([s["dq"] for s in states])
    tcp = np.array([s["tcp_m"] for s in states])
    config = PlannerConfig()
    assert np.all(q >= Q_MIN - 1e-6) and np.all(q <= Q_MAX + 1e-6)
    assert np.all(np.abs(dq) <= config.limits[0] * (1 + 1e-4))
    assert np.all(config.workspace.safe.contains(tcp, tolerance_m=1e-5))
    # the robot went to where the predictions pointed: each goal is a prediction's rendezvous point
    goals = [(np.array(s["goal_m"]), np.array(s["target_m"]), np.array(s["tcp_m"])) for s in states
             if s["goal_m"] is not None and s["target_m"] is not None]
    assert len(goals) > 30
    for goal, target, _ in goals[-5:]:
        expected = config.workspace.goals.clamp(target + [0.0, config.handover_offset_m, 0.0])
        np.testing.assert_allclose(goal, expected, atol=1e-5)
    start = np.array(states[0]["tcp_m"])
    last_goal, _, last_tcp = goals[-1]
    assert np.linalg.norm(last_tcp - last_goal) < 0.5 * np.linalg.norm(start - last_goal)


def _closer(states: list[dict]) -> bool:
    """The robot's hand, where it last had a goal, is less than half as far from it as it started
    (the three-process test's last check)."""
    goals = [(np.array(s["goal_m"]), np.array(s["tcp_m"])) for s in states
             if s["goal_m"] is not None and s["target_m"] is not None]
    if not goals:
        return False
    (last_goal, last_tcp), start = goals[-1], np.array(states[0]["tcp_m"])
    return bool(np.linalg.norm(last_tcp - last_goal) < 0.5 * np.linalg.norm(start - last_goal))


def _wait_until_closer(robot: subprocess.Popen, log: Path, timeout_s: float = 30.0) -> None:
    """Until the robot's log says ``_closer`` (its whole lines: the robot may be writing one)."""
    deadline = time.monotonic() + timeout_s
    while True:
        text = log.read_text() if log.exists() else ""
        if _closer([json.loads(line) for line in text[:text.rfind("\n") + 1].splitlines()]):
            return
        assert robot.poll() is None, robot.stderr.read()
        assert time.monotonic() < deadline, "the robot never came closer to its last goal"
        time.sleep(0.05)


def test_ctrl_c_stops_the_robot_after_a_whole_cycle_and_prints_its_counters(tmp_path: Path) -> None:
    import zmq

    address, log = f"tcp://127.0.0.1:{_free_port()}", tmp_path / "robot.jsonl"
    publisher = zmq.Context.instance().socket(zmq.PUB)
    publisher.setsockopt(zmq.LINGER, 0)
    publisher.bind(address)
    robot = _imureach("robot", "--sub", address, "--log", str(log), env={**os.environ, "OMP_NUM_THREADS": "1"})
    try:
        _wait_for_line(robot, "robot planner on")
        deadline = time.monotonic() + 60
        while not log.exists() or '"goal_m":[' not in log.read_text():  # until the robot took the goal
            assert time.monotonic() < deadline, "the robot never took the published target"
            publisher.send_multipart([b"imureach.prediction", json.dumps({"target_m": [0.15, -0.05, 0.1],
                                                                          "flags": [], "reach": 0}).encode()])
            time.sleep(0.05)
        robot.send_signal(signal.SIGINT)
        robot.wait(timeout=30)
    finally:
        if robot.poll() is None:
            robot.kill()
            robot.wait()
        publisher.close()
    printed = robot.stderr.read()
    assert robot.returncode == 0, printed
    cycles = len(log.read_text().splitlines())  # one state per cycle
    assert f"cycles {cycles}," in printed and "planner_goals 1" in printed, printed


def test_a_publish_address_in_use_is_refused_and_nothing_is_left_open(tmp_path: Path, monkeypatch) -> None:
    import zmq

    from imureach.robot import live
    from imureach.robot.panda import Panda
    from imureach.robot.planner import RendezvousPlanner

    listeners, logs = [], []

    class Recorded(live.Listener):
        def __init__(self, address: str) -> None:
            super().__init__(address)
            listeners.append(self)

    def recorded_open(*args, **options):
        logs.append(open(*args, **options))
        return logs[-1]

    monkeypatch.setattr(live, "Listener", Recorded)
    monkeypatch.setattr(live, "open", recorded_open, raising=False)
    address = f"tcp://127.0.0.1:{_free_port()}"
    taken = zmq.Context.instance().socket(zmq.PUB)
    taken.setsockopt(zmq.LINGER, 0)
    taken.bind(address)
    try:
        refused = f"cannot publish the robot's state on {address}: .*; choose another with --pub"
        with pytest.raises(ValueError, match=refused):
            live.LiveRobot(RendezvousPlanner(Panda()), live.LiveConfig(log=tmp_path / "robot.jsonl", pub=address))
    finally:
        taken.close()
    assert len(listeners) == 1 and listeners[0].socket.closed
    assert len(logs) == 1 and logs[0].closed


@pytest.mark.hostile("malformed robot messages")
def test_the_live_planner_skips_malformed_messages_and_keeps_the_good_goal(tmp_path: Path) -> None:
    import threading

    import zmq

    from imureach.robot.live import LiveConfig, LiveRobot
    from imureach.robot.panda import Panda
    from imureach.robot.planner import RendezvousPlanner

    address = f"tcp://127.0.0.1:{_free_port()}"
    publisher = zmq.Context.instance().socket(zmq.PUB)
    publisher.setsockopt(zmq.LINGER, 0)
    publisher.bind(address)
    planner = RendezvousPlanner(Panda())
    robot = LiveRobot(planner, LiveConfig(sub=address, log=tmp_path / "robot.jsonl"))
    good = [0.15, -0.05, 0.1]
    sent = threading.Event()

    def publish() -> None:
        time.sleep(0.5)  # the subscription is in place
        topic = b"imureach.prediction"
        for payload in (json.dumps({"target_m": good, "flags": [], "reach": 0}).encode(), b"{not json", b"[1, 2]",
                        json.dumps({"target_m": [float("nan"), 0, 0], "flags": [], "reach": 0}).encode(),
                        json.dumps({"target_m": "far away", "flags": [], "reach": 0}).encode()):
            publisher.send_multipart([topic, payload])
            time.sleep(0.05)
        time.sleep(0.3)
        sent.set()
        robot.stop.set()

    thread = threading.Thread(target=publish)
    thread.start()
    try:
        counters = robot.run()
        thread.join()
        assert sent.is_set()
        assert counters["malformed"] == 2 and counters["predictions"] == 3 and counters["targets_ignored"] == 2
        assert planner.counters["goals"] == 1
        np.testing.assert_allclose(planner.goal_m, planner.rendezvous_point(np.array(good)))
        # one batch, queued before the next run's first cycle drains it: a malformed target after a
        # good one does not hide it
        newer = [-0.1, -0.05, 0.0]
        for payload in (json.dumps({"target_m": newer, "flags": [], "reach": 1}).encode(),
                        json.dumps({"target_m": [0, float("inf"), 0], "flags": [], "reach": 1}).encode(), b"{not json"):
            publisher.send_multipart([b"imureach.prediction", payload])
        time.sleep(0.3)
        robot.stop.clear()
        threading.Timer(0.1, robot.stop.set).start()
        counters = robot.run()
    finally:
        thread.join()
        robot.close()
        publisher.close()
    assert counters["malformed"] == 3 and counters["predictions"] == 5 and counters["targets_ignored"] == 3
    assert planner.counters["goals"] == 2
    np.testing.assert_allclose(planner.goal_m, planner.rendezvous_point(np.array(newer)))


def test_the_robot_publishes_its_state_as_it_logs_it(tmp_path: Path) -> None:
    from imureach.robot.live import LiveConfig, LiveRobot
    from imureach.robot.panda import Panda
    from imureach.robot.planner import RendezvousPlanner
    from imureach.stream.wire import STATE_TOPIC, decode, subscriber

    address, log = f"tcp://127.0.0.1:{_free_port()}", tmp_path / "robot.jsonl"
    robot = LiveRobot(RendezvousPlanner(Panda()), LiveConfig(sub=f"tcp://127.0.0.1:{_free_port()}", log=log,
                                                            pub=address))
    watcher = subscriber(address, (STATE_TOPIC,))
    try:
        time.sleep(0.2)  # the subscription is in place
        for _ in range(3):
            robot.cycle()
        parts = [watcher.recv_multipart() for _ in range(3) if watcher.poll(5000)]
    finally:
        watcher.close()
        robot.close()
    assert [p[0] for p in parts] == [STATE_TOPIC] * 3
    assert [decode(p, frozenset({"robot"})) for p in parts] == [("robot", json.loads(line))
                                                                for line in log.read_text().splitlines()]
    assert robot.counters["pub_dropped"] == 0
