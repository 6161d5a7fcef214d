"""make_source: a spec and the caller's settings make the source; a spec it cannot use names the forms."""

from __future__ import annotations

from pathlib import Path

import pytest

from imureach.errors import InputError
from imureach.stream.protocol.legacy import LegacyUnits
from imureach.stream.sources import (
    ReplayConfig,
    ReplaySource,
    SerialConfig,
    SerialSource,
    decoder_options,
    make_source,
)


def test_a_serial_spec_takes_its_port_and_the_callers_settings() -> None:
    settings = SerialConfig(port="", protocol="framed", baud=115200, sample_rate_hz=100.0, poll="spin")
    source = make_source("serial:/dev/ttyACM7", serial=settings)
    try:
        assert isinstance(source, SerialSource)
        assert source.config == SerialConfig(port="/dev/ttyACM7", protocol="framed", baud=115200,
                                             sample_rate_hz=100.0, poll="spin")
        assert source.description == "serial:/dev/ttyACM7" and source.sample_rate_hz == 100.0
    finally:
        source.close()


def test_a_replay_spec_reads_the_dataset(small_dataset_dir: Path) -> None:
    source = make_source(f"replay:{small_dataset_dir}", replay=ReplayConfig(dataset=Path(), realtime=True))
    assert isinstance(source, ReplaySource)
    assert source.config == ReplayConfig(dataset=small_dataset_dir, realtime=True)
    assert source.description == f"replay:{small_dataset_dir}" and source.sample_rate_hz == 60.0
    first = next(iter(source))
    assert first.reason == "episode" and first.truth["target_cell"]  # each episode after its boundary


@pytest.mark.parametrize(("spec", "kinds", "forms"), [
    ("usb", ("serial", "replay"), "serial:PORT (e.g. serial:/dev/ttyACM0) or replay:DATASET_FOLDER"),
    ("serial:", ("serial", "replay"), "serial:PORT (e.g. serial:/dev/ttyACM0) or replay:DATASET_FOLDER"),
    ("replay:data", ("serial",), "serial:PORT (e.g. serial:/dev/ttyACM0)"),  # `imureach record` takes the band only
])
def test_a_spec_it_cannot_use_names_the_forms(spec: str, kinds: tuple[str, ...], forms: str) -> None:
    with pytest.raises(InputError) as error:
        make_source(spec, kinds=kinds)
    assert str(error.value) == f"--source {spec!r}: use {forms}"


def test_decoder_options_carry_the_legacy_units() -> None:
    assert decoder_options("legacy", "rad/s,m/s^2,uT") == {"units": LegacyUnits(gyro="rad/s", accel="m/s^2", mag="uT")}
    assert decoder_options("framed", "anything") == {}  # a framed device states its units
    with pytest.raises(ValueError, match=r"LegacyUnits.gyro: unknown unit 'rpm'"):
        decoder_options("legacy", "rpm,g,uT")
