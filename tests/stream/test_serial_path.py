"""The serial path over a real pseudo-terminal: simulated device -> pyserial -> decoder -> pipeline."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from imureach.models.checkpoint import Checkpoint
from imureach.sim.band import DeviceConfig, SimulatedDevice
from imureach.sim.reaches import band_reaches, played_frames
from imureach.stream.listen import Listener
from imureach.stream.pipeline import Pipeline, PipelineConfig
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.protocol.legacy import LegacyUnits
from imureach.stream.sample import ImuSample
from imureach.stream.sinks import ZmqSink
from imureach.stream.sources import Boundary, Idle, SerialConfig, SerialSource
from tests.stream.test_listen_fuzz import free_port

FAST = 600.0  # Hz: the pty does not care, and the tests finish ten times sooner


def start_device(tmp_path: Path, protocol: str, reaches: int | None, rest_s: float = 0.2, rate: float = FAST,
                 hold_s: float = DeviceConfig().hold_s):
    # a reader starved by a loaded machine must not lose bytes: these tests compare every sample
    device = SimulatedDevice(DeviceConfig(protocol=protocol, reaches=reaches, rest_s=rest_s, hold_s=hold_s,
                                          sample_rate_hz=rate, max_backlog_bytes=1 << 24),
                             link=tmp_path / "device", truth=tmp_path / "truth.jsonl")
    device.plug()
    return device


def sent_values(reaches: int, rest_s: float, rate: float = FAST, hold_s: float = DeviceConfig().hold_s) -> np.ndarray:
    rest, hold = round(rest_s * rate), round(hold_s * rate)
    frames = [played_frames(r.imu, rest, hold, last=n + 1 == reaches)
              for n, r in zip(range(reaches), band_reaches(1000))]
    return np.concatenate(frames)


def collect(source: SerialSource, count: int, timeout_s: float = 30.0, after_boundary: bool = False) -> list:
    """Items up to ``count`` samples (counted from the first Boundary if ``after_boundary``); no Idle."""
    items, samples, counting, deadline = [], 0, not after_boundary, time.monotonic() + timeout_s
    for item in source:
        if isinstance(item, Idle):
            continue
        items.append(item)
        counting = counting or isinstance(item, Boundary)
        samples += counting and isinstance(item, ImuSample)
        if samples >= count or time.monotonic() > deadline:
            break
    return items


def wait_until(condition, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "the condition never came true"
        time.sleep(0.005)


@pytest.mark.parametrize("protocol, poll", [("legacy", "block"), ("framed", "block"), ("legacy", "spin")])
def test_every_sample_arrives_intact(tmp_path: Path, protocol: str, poll: str) -> None:
    # the first 1200 samples (two reaches and the next one's rest) of a 600 Hz device with 0.2 s rests (per reach
    # 120 rest, 120 reach and 300 hold frames), sent four times as fast. The device plays on past them: what a
    # starved reader left in its backlog goes out with its next sample (after its last one, nothing would)
    speedup = 4
    device = start_device(tmp_path, protocol, reaches=None, rest_s=0.2 / speedup, rate=speedup * FAST,
                          hold_s=DeviceConfig().hold_s / speedup)
    source = SerialSource(SerialConfig(port=str(tmp_path / "device"), protocol=protocol, poll=poll))
    expected = sent_values(3, 0.2)[:1200]
    runner = threading.Thread(target=device.run)
    items = []
    try:
        source_iter = iter(source)
        runner.start()
        items = collect(source_iter, len(expected))
    finally:
        device.close()
        runner.join()
        source.close()
    samples = [i for i in items if isinstance(i, ImuSample)]
    assert len(samples) == len(expected)
    got = np.array([s.values for s in samples])
    if protocol == "framed":
        np.testing.assert_array_equal(got, expected)  # float32 on the wire, bit for bit
        assert [s.seq for s in samples] == list(range(len(expected)))
    else:
        np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-6)  # through deg/s, g and mG
    assert source.decoder.counters["lost"] == 0 and source.decoder.counters["resyncs"] == 0


@pytest.mark.parametrize("poll", ["block", "spin"])
def test_unplugged_device_is_found_again(tmp_path: Path, poll: str) -> None:
    device = start_device(tmp_path, "framed", reaches=None, rate=240.0)
    source = SerialSource(SerialConfig(port=str(tmp_path / "device"), protocol="framed", reconnect_initial_s=0.02,
                                       poll=poll))
    runner = threading.Thread(target=device.run)
    runner.start()
    items: list = []
    try:
        stream = iter(source)
        items += collect(stream, 50)
        device.unplug()
        sent = device.counters["samples_sent"]
        wait_until(lambda: device.counters["samples_sent"] >= sent + 10)  # samples go nowhere meanwhile
        assert device.counters["bytes_unplugged"] > 0
        device.plug()  # a new pty behind the same link, as a replugged USB device gets a new node
        items += collect(stream, 50, after_boundary=True)
    finally:
        device.close()
        runner.join()
        source.close()
    boundaries = [i for i in items if isinstance(i, Boundary)]
    assert [b.reason for b in boundaries] == ["reconnect"]
    assert source.counters["disconnects"] == 1 and source.counters["reconnects"] == 1
    after = [i for i in items[items.index(boundaries[0]):] if isinstance(i, ImuSample)]
    assert len(after) == 50 and after[0].lost_before == 0  # a fresh decoder: no phantom gap


def test_serial_path_predicts_what_direct_stepping_predicts(tmp_path: Path, tiny_target: Checkpoint) -> None:
    """Device -> pty -> decoder -> pipeline -> ZeroMQ -> listener equals the predictor on the raw values."""
    reaches, rest_s = 3, 0.5
    # the first 1200 samples (three reaches and the next one's rest) of a 240 Hz device with 0.5 s rests and holds
    # (120 frames each), sent four times as fast: a sample the loop takes late is only flagged stale. The device
    # plays on past them, so what a lagging loop left in its backlog still goes out
    speedup = 4
    device = start_device(tmp_path, "framed", reaches=None, rest_s=rest_s / speedup, rate=speedup * 240.0,
                          hold_s=DeviceConfig().hold_s / speedup)
    address = f"tcp://127.0.0.1:{free_port()}"
    sink = ZmqSink(address)
    listener = Listener(address)
    time.sleep(0.2)  # let the subscription reach the publisher
    source = SerialSource(SerialConfig(port=str(tmp_path / "device"), protocol="framed"))
    predictor = StreamingPredictor(tiny_target, PredictorConfig())
    expected_values = sent_values(reaches + 1, rest_s, 240.0)[:1200]
    pipeline = Pipeline(source, predictor, [sink], PipelineConfig(max_samples=len(expected_values)))
    runner = threading.Thread(target=device.run)
    streamer = threading.Thread(target=pipeline.run)
    streamer.start()
    runner.start()
    messages = []
    try:
        for message in listener.messages(timeout_s=30.0):
            messages.append(message)
            if len(messages) == len(expected_values):
                break
    finally:
        streamer.join(timeout=30)
        device.close()
        runner.join()
        source.close()
        sink.close()
        listener.close()
    direct = StreamingPredictor(tiny_target, PredictorConfig())
    reference = [direct.step(ImuSample(v, 0.0)) for v in expected_values]
    assert len(messages) == len(reference)
    assert sum("onset" in m["flags"] for m in messages) == reaches
    for message, want in zip(messages, reference):
        assert message["reach"] == want.reach and set(message["flags"]) - {"stale"} == set(want.flags)
        if want.target_m is None:
            assert message["target_m"] is None
        else:
            np.testing.assert_allclose(message["target_m"], want.target_m, atol=2e-6)
        np.testing.assert_allclose(message["wrist_m"], want.wrist_m, atol=2e-6)
    assert [m["seq"] for m in messages] == list(range(len(messages)))


def test_legacy_units_are_configurable(tmp_path: Path) -> None:
    units = LegacyUnits(gyro="rad/s", accel="m/s^2", mag="uT")
    device = SimulatedDevice(DeviceConfig(protocol="legacy", reaches=1, rest_s=0.0, sample_rate_hz=FAST,
                                          encoder_options={"units": units}, max_backlog_bytes=1 << 24),
                             link=tmp_path / "device")
    device.plug()
    source = SerialSource(SerialConfig(port=str(tmp_path / "device"), protocol="legacy",
                                       decoder_options={"units": units}))
    runner = threading.Thread(target=device.run)
    try:
        stream = iter(source)
        runner.start()
        samples = [i for i in collect(stream, 120) if isinstance(i, ImuSample)]
    finally:
        device.close()
        runner.join()
        source.close()
    np.testing.assert_array_equal(np.array([s.values for s in samples]), sent_values(1, 0.0)[:120])
