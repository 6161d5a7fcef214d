"""The loop's fault handling: bad values, gaps, sinks that fail or lag, a mismatched device."""

from __future__ import annotations

import io
import json
import re
import threading
import time
from collections import Counter

import numpy as np
import pytest

from imureach.data.dataset import Dataset
from imureach.data.schema import IMU_CHANNELS
from imureach.models.checkpoint import Checkpoint
from imureach.stream.pipeline import Pipeline
from imureach.stream.predictor import PredictorConfig, StreamError, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.stream.sinks import JsonLinesSink, ZmqSink, make_sink
from imureach.stream.sources import Boundary
from imureach.train.data import episode_arrays
from tests.stream.test_listen_fuzz import free_port

REPLAY = PredictorConfig(onset="none")


class ListSource:
    """Samples from a list, as a device would hand them over."""

    def __init__(self, items, channels=IMU_CHANNELS) -> None:
        self.items, self.channels = items, channels
        self.sample_rate_hz, self.description, self.counters = 60.0, "the test list", Counter()

    def __iter__(self):
        return iter(self.items)


class FailingSink:
    counters: Counter = Counter()

    def publish(self, message):
        raise OSError("disk full")

    def publish_counters(self, counters):
        raise OSError("disk full")

    def close(self):
        pass


@pytest.fixture(scope="module")
def episode(written_dataset: Dataset) -> np.ndarray:
    return episode_arrays(written_dataset, "test").imu[0]


def samples_of(imu: np.ndarray) -> list[ImuSample]:
    return [ImuSample(values=v.copy(), received_s=time.perf_counter(), seq=t) for t, v in enumerate(imu)]


def test_bad_values_are_counted_and_bridged(tiny_target: Checkpoint, episode: np.ndarray) -> None:
    samples = samples_of(episode)
    samples[30].values[0] = np.nan
    samples[31].values[4] = 1e6  # beyond any accelerometer's range
    out = io.StringIO()
    pipeline = Pipeline(ListSource(samples), StreamingPredictor(tiny_target, REPLAY), [JsonLinesSink(stream=out)])
    counters = pipeline.run()
    assert counters["nan"] == 1 and counters["out_of_range"] == 1 and counters["gaps"] == 1
    assert counters["predictions"] == len(samples) - 2
    messages = [json.loads(line) for line in out.getvalue().splitlines()]
    assert messages[30]["seq"] == 32 and "gap" in messages[30]["flags"] and "filled" in messages[30]["flags"]
    assert messages[30]["reach_s"] == pytest.approx(32 / 60)  # the two lost samples were filled in


def test_a_failing_sink_does_not_stop_the_loop(tiny_target: Checkpoint, episode: np.ndarray) -> None:
    out = io.StringIO()
    sinks = [FailingSink(), JsonLinesSink(stream=out)]
    counters = Pipeline(ListSource(samples_of(episode)), StreamingPredictor(tiny_target, REPLAY), sinks).run()
    assert counters["sink_errors"] >= len(episode)
    assert len(out.getvalue().splitlines()) == len(episode)


def test_boundaries_reset_the_reach(tiny_target: Checkpoint, episode: np.ndarray) -> None:
    items = samples_of(episode[:40]) + [Boundary("episode")] + samples_of(episode[:40])
    out = io.StringIO()
    Pipeline(ListSource(items), StreamingPredictor(tiny_target, REPLAY), [JsonLinesSink(stream=out)]).run()
    reach_s = [json.loads(line)["reach_s"] for line in out.getvalue().splitlines()]
    assert reach_s[39] == pytest.approx(39 / 60) and reach_s[40] == 0.0


def test_a_device_without_the_models_channels_is_refused_at_start(tiny_target: Checkpoint, episode) -> None:
    wrist_only = tuple(c for c in IMU_CHANNELS if c.startswith("wrist"))
    pipeline = Pipeline(ListSource(samples_of(episode), wrist_only), StreamingPredictor(tiny_target, REPLAY), [])
    with pytest.raises(StreamError, match=r"that the test list does not send"):
        pipeline.run()
    assert pipeline.counters["predictions"] == 0


def test_a_subscriber_that_never_reads_does_not_block(tiny_target: Checkpoint, episode: np.ndarray) -> None:
    import zmq

    address = f"tcp://127.0.0.1:{free_port()}"
    sink = ZmqSink(address, high_water_mark=10)
    idle = zmq.Context.instance().socket(zmq.SUB)
    idle.setsockopt(zmq.RCVHWM, 10)
    idle.setsockopt(zmq.RCVBUF, 4096)
    idle.connect(address)
    idle.setsockopt(zmq.SUBSCRIBE, b"")
    time.sleep(0.2)
    samples = samples_of(np.concatenate([episode] * 40))  # thousands of messages, none read
    pipeline = Pipeline(ListSource(samples), StreamingPredictor(tiny_target, REPLAY), [sink])
    worker = threading.Thread(target=pipeline.run)
    worker.start()
    worker.join(timeout=120)
    try:
        assert not worker.is_alive()
        assert pipeline.counters["predictions"] == len(samples)
    finally:
        sink.close()
        idle.close()


def test_sink_specs() -> None:
    with pytest.raises(ValueError, match=r"unknown sink 'udp:1': use zmq\[:ADDRESS\], zmq\+msgpack\[:ADDRESS\], "
                                         r"jsonl\[:FILE\], lsl or mcap:FILE"):
        make_sink("udp:1")
    address = f"tcp://127.0.0.1:{free_port()}"
    first = make_sink(f"zmq:{address}")
    try:
        with pytest.raises(ValueError, match=rf"cannot publish on {re.escape(address)}: .*; "
                                             r"choose another with --sink zmq:ADDRESS"):
            make_sink(f"zmq:{address}")
    finally:
        first.close()


@pytest.mark.parametrize("encoding", ["zmq", "zmq+msgpack"])
def test_both_encodings_reach_the_listener_unchanged(tiny_target: Checkpoint, episode: np.ndarray,
                                                     encoding: str) -> None:
    from imureach.stream.listen import Listener

    spec = f"{encoding}:tcp://127.0.0.1:{free_port()}"
    sink = make_sink(spec)
    listener = Listener(spec.split(":", 1)[1])
    time.sleep(0.2)
    out = io.StringIO()
    Pipeline(ListSource(samples_of(episode)), StreamingPredictor(tiny_target, REPLAY),
             [sink, JsonLinesSink(stream=out)]).run()
    try:
        received = [m for _, m in zip(range(len(episode)), listener.messages(timeout_s=5.0))]
    finally:
        sink.close()
        listener.close()
    assert received == [json.loads(line) for line in out.getvalue().splitlines()]


def test_the_listener_skips_what_it_cannot_decode_and_reads_on() -> None:
    import zmq

    from imureach.stream.listen import Listener
    from imureach.stream.wire import PREDICTION_TOPIC

    address = f"tcp://127.0.0.1:{free_port()}"
    publisher = zmq.Context.instance().socket(zmq.PUB)
    publisher.setsockopt(zmq.LINGER, 0)
    publisher.bind(address)
    listener = Listener(address)
    time.sleep(0.2)  # the subscription is in place
    try:
        for parts in ([PREDICTION_TOPIC, b"{not json"], [PREDICTION_TOPIC, b"[1, 2]"],
                      [PREDICTION_TOPIC + b".msgpack", b"\xc1"], [PREDICTION_TOPIC, b"\xff\xfe"],
                      [PREDICTION_TOPIC, b"{}", b"extra"], [PREDICTION_TOPIC, json.dumps({"seq": 7}).encode()]):
            publisher.send_multipart(parts)
        received = list(listener.messages(timeout_s=1.0))
    finally:
        listener.close()
        publisher.close()
    assert received == [{"seq": 7}] and listener.undecodable == 5
