"""A stream without samples (a port that does not exist, a silent or garbled device) says what it
waits for: a status message to its subscribers at least once a second, a rare line for the
user, and, when asked, an error after a stated time."""

from __future__ import annotations

import io
import json
import os
import time
import tty
from pathlib import Path

import pytest

from imureach.cli import main
from imureach.models.checkpoint import Checkpoint
from imureach.robot.live import LiveConfig, LiveRobot
from imureach.robot.panda import Panda
from imureach.robot.planner import RendezvousPlanner
from imureach.stream.listen import Listener
from imureach.stream.message import STATUS_SCHEMA
from imureach.stream.pipeline import Pipeline, PipelineConfig
from imureach.stream.predictor import StreamError, StreamingPredictor
from imureach.stream.sinks import JsonLinesSink, ZmqSink
from imureach.stream.sources import SerialConfig, SerialSource, Waiting
from tests.stream.test_listen_fuzz import free_port

pytestmark = pytest.mark.hostile("absent or silent device")


def test_an_absent_port_is_reported_each_second_and_given_up_on(tiny_target: Checkpoint, tmp_path: Path) -> None:
    address = f"tcp://127.0.0.1:{free_port()}"
    sink, lines = ZmqSink(address), io.StringIO()
    listener = Listener(address)
    robot = LiveRobot(RendezvousPlanner(Panda()), LiveConfig(sub=address))
    port = tmp_path / "no-band"
    source = SerialSource(SerialConfig(port=str(port), reconnect_initial_s=0.5, reconnect_max_s=2.0))
    told: list[str] = []
    pipeline = Pipeline(source, StreamingPredictor(tiny_target), [sink, JsonLinesSink(stream=lines)],
                        PipelineConfig(give_up_after_s=2.6), tell=told.append)
    time.sleep(0.3)  # both subscriptions reach the publisher
    started = time.perf_counter()
    try:
        with pytest.raises(StreamError, match=rf"no samples from serial:{port} for [23] s \(waiting for "
                                              rf"serial:{port} to open \(.*No such file or directory.*\)\); check "
                                              "that the device is on and its port is right, or wait longer with "
                                              "--give-up-after"):
            pipeline.run()
        elapsed = time.perf_counter() - started
        received = list(listener.messages(timeout_s=0.5))
        robot.cycle()
    finally:
        source.close()
        sink.close()
        listener.close()
        robot.close()
    assert 2.6 <= elapsed < 3.6
    statuses = [m for m in received if m.get("topic") == "status"]
    assert len(statuses) == len(received) == pipeline.counters["status_sent"] >= 2  # at 1 and 2 s
    assert robot.counters["stream_status"] == len(statuses) and robot.counters["predictions"] == 0
    gaps = [b["published_s"] - a["published_s"] for a, b in zip(statuses, statuses[1:])]
    assert all(gap < 1.3 for gap in gaps), gaps  # at least once a second, though the port is retried every 2 s
    assert statuses[0]["schema"] == STATUS_SCHEMA and statuses[0]["state"] == "waiting"
    assert statuses[0]["source"] == f"serial:{port}" and statuses[0]["waiting_for"].startswith(f"serial:{port} to open")
    assert [json.loads(line)["schema"] for line in lines.getvalue().splitlines()] == [STATUS_SCHEMA] * len(statuses)
    assert len(told) == 1 and told[0].startswith(f"no samples for 1 s: waiting for serial:{port} to open (")
    assert told[0].endswith(", giving up after 2.6 s")


def test_a_silent_or_garbled_device_is_waited_for_by_name(tmp_path: Path) -> None:
    master, slave = os.openpty()
    tty.setraw(slave)
    source = SerialSource(SerialConfig(port=os.ttyname(slave)))
    try:
        items = iter(source)
        assert next(items) == Waiting(f"samples from serial:{os.ttyname(slave)}")  # open, nothing sent
        os.write(master, b"\xff" * 8)
        time.sleep(0.1)
        assert next(items) == Waiting(f"samples from serial:{os.ttyname(slave)} (bytes arrive, none decode as legacy)")
    finally:
        source.close()
        os.close(master)
        os.close(slave)


def test_stream_gives_up_when_asked_and_says_why(saved_target_dir: Path, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture) -> None:
    port, out = tmp_path / "no-band", tmp_path / "predictions.jsonl"
    assert main(["stream", "--source", f"serial:{port}", "--model", str(saved_target_dir), "--give-up-after", "1.5",
                 "--sink", f"jsonl:{out}"]) == 2
    err = capsys.readouterr().err
    assert f"imureach stream: no samples for 1 s: waiting for serial:{port} to open (" in err
    assert f"imureach: error: no samples from serial:{port} for 2 s (waiting for serial:{port} to open" in err
    assert [json.loads(line)["schema"] for line in out.read_text().splitlines()] == [STATUS_SCHEMA]  # at 1 s
    for bad in ("0", "-1", "nan", "inf"):
        assert main(["stream", "--source", f"serial:{port}", "--model", str(saved_target_dir),
                     "--give-up-after", bad]) == 2
        assert f"--give-up-after {float(bad):g}: expected a positive number of seconds, e.g. 30" in \
            capsys.readouterr().err


def test_a_status_message_is_not_a_prediction_for_the_listener() -> None:
    listener = Listener(f"tcp://127.0.0.1:{free_port()}")
    try:
        status = {"schema": STATUS_SCHEMA, "state": "waiting", "source": "serial:x", "waiting_for": "samples from x",
                  "quiet_s": 2.0}
        message = listener.accept([b"imureach.status", json.dumps(status).encode()])
        assert message == {**status, "topic": "status"}
        assert listener.describe(message) == "stream waiting: samples from x (2 s without samples)"
    finally:
        listener.close()
