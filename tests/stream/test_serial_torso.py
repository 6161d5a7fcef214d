"""A three-band device over a real pseudo-terminal: the serial source yields the torso with every
sample, NaN while its blocks drop out, counted, and the arm channels it reports never change."""

from __future__ import annotations

import os
import time
import tty

import numpy as np
import pytest

from imureach.data.schema import IMU_CHANNELS
from imureach.stream.protocol.framed import encode_frame
from imureach.stream.sample import ImuSample
from imureach.stream.sources import SerialConfig, SerialSource, Waiting

pytest.importorskip("serial")


@pytest.fixture
def pty():
    master, slave = os.openpty()
    tty.setraw(slave)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)


def test_serial_source_carries_the_torso_and_its_gap(pty) -> None:
    master, port = pty
    rng = np.random.default_rng(0)
    values, torso = rng.uniform(-20, 20, (20, 18)), rng.uniform(-20, 20, (20, 9))
    blocks = [0x1FF] * 8 + [0x3F] * 4 + [0x1FF] * 8  # the torso's cable drops out for four samples
    data = b"".join(encode_frame(v, i, 16667 * i, b, t) for i, (v, t, b) in enumerate(zip(values, torso, blocks)))
    source = SerialSource(SerialConfig(port=port, protocol="framed", baud=115200))
    items = iter(source)
    try:
        assert isinstance(next(items), Waiting)  # the port is open, nothing sent yet
        os.write(master, data)
        samples, channels, deadline = [], set(), time.monotonic() + 10.0
        while len(samples) < 20 and time.monotonic() < deadline:
            item = next(items)
            if isinstance(item, ImuSample):
                samples.append(item)
                channels.add(source.channels)
    finally:
        source.close()
    assert [s.seq for s in samples] == list(range(20))
    np.testing.assert_array_equal(np.array([s.values for s in samples]), values.astype(np.float32))
    got = np.array([s.torso for s in samples])
    assert np.isnan(got[8:12]).all()
    np.testing.assert_array_equal(np.delete(got, range(8, 12), 0), np.delete(torso, range(8, 12), 0).astype(np.float32))
    assert source.decoder.counters["torso_missing"] == 4 and source.decoder.counters["torso_samples"] == 20
    assert channels == {IMU_CHANNELS}  # a torso drop-out does not change what the arm bands send
