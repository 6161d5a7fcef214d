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
