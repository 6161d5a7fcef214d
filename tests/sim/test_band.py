"""The simulated band on its pseudo-terminal, read by the host's serial source."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from imureach.stream.sample import ImuSample
from imureach.stream.sources import SerialConfig, SerialSource
from tests.stream.test_serial_path import collect, sent_values, start_device


@pytest.mark.hostile("start order", data=True)
def test_the_band_waits_for_its_reader(tmp_path: Path) -> None:
    """A recorder started after the band gets the first reach too: nothing is played to nobody."""
    device = start_device(tmp_path, "framed", reaches=1)
    runner = threading.Thread(target=device.run)
    runner.start()
    source = SerialSource(SerialConfig(port=str(tmp_path / "device"), protocol="framed"))
    expected = sent_values(1, 0.2)
    try:
        time.sleep(0.5)  # at 600 Hz, 300 samples would have been sent to nobody
        assert device.counters["samples_sent"] == 0
        samples = [i for i in collect(iter(source), len(expected)) if isinstance(i, ImuSample)]
    finally:
        device.close()
        runner.join()
        source.close()
    assert [s.seq for s in samples] == list(range(len(expected)))
    np.testing.assert_array_equal(np.array([s.values for s in samples]), expected)


@pytest.mark.hostile("slow reader", data=True)
@pytest.mark.parametrize("drained", [True, False])
def test_what_a_slow_reader_left_behind_still_arrives_after_the_last_sample(tmp_path: Path, monkeypatch,
                                                                           drained: bool) -> None:
    """A reader that holds the port but reads nothing until the band has sent its last sample still
    gets every sample (the pty holds a few kB; the rest waits in the band's backlog, as in the
    host's buffer over USB); without the drain the backlog's tail is lost (the check is meaningful)."""
    import os

    from imureach.sim.band import SimulatedDevice
    from imureach.stream.protocol import make_decoder

    if not drained:
        monkeypatch.setattr(SimulatedDevice, "_drain", lambda self, timeout_s=2.0: None)
    device = start_device(tmp_path, "framed", reaches=3)
    expected = sent_values(3, 0.2)
    reader = os.open(str(tmp_path / "device"), os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    runner = threading.Thread(target=device.run)
    runner.start()
    data, quiet_since = bytearray(), None
    try:
        while device.counters["samples_sent"] < len(expected):
            time.sleep(0.01)  # the reader reads nothing meanwhile
        while quiet_since is None or time.monotonic() - quiet_since < 0.5:  # then all there is
            try:
                data += os.read(reader, 65536)
                quiet_since = None
            except BlockingIOError:
                quiet_since = quiet_since or time.monotonic()
                time.sleep(0.01)
    finally:
        device.close()
        runner.join()
        os.close(reader)
    samples = [i for i in make_decoder("framed").feed(bytes(data), 0.0) if isinstance(i, ImuSample)]
    if drained:
        assert [s.seq for s in samples] == list(range(len(expected)))
        np.testing.assert_array_equal(np.array([s.values for s in samples]), expected)
    else:
        assert len(samples) < len(expected)
