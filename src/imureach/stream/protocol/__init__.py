"""Byte-level serial protocols: pure encoders and decoders, no serial I/O.

``legacy`` is the original device's marked float32 stream (two bands); ``framed`` is our
COBS-framed, CRC-checked packet for new firmware, with two bands or three (the torso's in
``ImuSample.torso``). Both decoders take arbitrary chunks and count what they could not decode
instead of raising. docs/protocol.md describes the bytes.
"""

from __future__ import annotations

from collections import Counter
from typing import Protocol

import numpy as np

from imureach.errors import InputError
from imureach.stream.protocol.framed import FramedDecoder, FramedEncoder
from imureach.stream.protocol.legacy import LegacyDecoder, LegacyEncoder, LegacyUnits
from imureach.stream.sample import ImuSample

PROTOCOLS = ("legacy", "framed")
_DECODERS = {"legacy": LegacyDecoder, "framed": FramedDecoder}
_ENCODERS = {"legacy": LegacyEncoder, "framed": FramedEncoder}


class Decoder(Protocol):
    counters: Counter[str]

    def feed(self, data: bytes, received_s: float) -> list[ImuSample]:
        """Samples completed by ``data`` (any chunk of the stream); bad bytes are counted, never raised."""
        ...


class Encoder(Protocol):
    def encode(self, values: np.ndarray, seq: int, device_time_s: float) -> bytes:
        """The bytes a device sends for (18,) values in rad/s, m/s^2, uT (IMU_CHANNELS order)."""
        ...


def _check_name(name: str) -> None:
    if name not in PROTOCOLS:
        expected = ", ".join(repr(p) for p in PROTOCOLS)
        raise InputError(f"unknown protocol {name!r} (expected one of {expected})")


def make_decoder(name: str, **options) -> Decoder:
    """A fresh decoder; options go to its constructor (legacy: ``units=LegacyUnits(...)``)."""
    _check_name(name)
    return _DECODERS[name](**options)


def make_encoder(name: str, **options) -> Encoder:
    """A fresh encoder; options go to its constructor (legacy: ``units``, framed: ``blocks``, 0x1FF
    for a three-band device, whose ``encode`` then takes ``torso=``)."""
    _check_name(name)
    return _ENCODERS[name](**options)


__all__ = [
    "PROTOCOLS",
    "Decoder",
    "Encoder",
    "FramedDecoder",
    "FramedEncoder",
    "LegacyDecoder",
    "LegacyEncoder",
    "LegacyUnits",
    "make_decoder",
    "make_encoder",
]
