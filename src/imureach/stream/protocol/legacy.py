"""The original device's stream: marked float32 blocks, no checksum, no sequence number.

Each 3-axis block is one little-endian float32 marker followed by x, y, z; a sample is the six
blocks in ``IMU_CHANNELS`` order (96 bytes). The receiver finds its place by the markers alone.
See docs/protocol.md for the byte layout and the resynchronisation policy.
"""

from __future__ import annotations

import math
import struct
from collections import Counter

import numpy as np

from imureach.data.legacy_units import LegacyUnits
from imureach.errors import InputError
from imureach.stream.sample import N_VALUES, ImuSample

# wrist gyro, accel, mag, upper-arm gyro, accel, mag: the order of IMU_CHANNELS
MARKERS: tuple[float, ...] = (1000001.0, 1000002.0, 1000003.0, 2000001.0, 2000002.0, 2000003.0)
MARKER_BYTES: tuple[bytes, ...] = tuple(struct.pack("<f", m) for m in MARKERS)
BLOCK_BYTES = 16  # marker + x, y, z
SAMPLE_BYTES = BLOCK_BYTES * len(MARKERS)  # 96
COUNTER_NAMES = ("samples", "bytes_skipped", "resyncs", "lost")

def pack_raw(raw: np.ndarray) -> bytes:
    """One sample's 96 bytes from (18,) raw values already in the wire units."""
    blocks = np.empty((len(MARKERS), 4), dtype="<f4")
    blocks[:, 0] = MARKERS
    blocks[:, 1:] = np.asarray(raw, dtype=np.float64).reshape(len(MARKERS), 3)
    return blocks.tobytes()


def _check_values(values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (N_VALUES,):
        raise InputError(f"values must have shape ({N_VALUES},) in IMU_CHANNELS order, got {values.shape}")
    return values


class LegacyEncoder:
    """What the original device sends: SI values converted to ``units`` and marked."""

    def __init__(self, units: LegacyUnits = LegacyUnits()) -> None:
        self.units = units
        self._to_si = units.to_si()

    def encode(self, values: np.ndarray, seq: int = 0, device_time_s: float = 0.0) -> bytes:
        """96 bytes for (18,) values in rad/s, m/s^2, uT; ``seq`` and ``device_time_s`` are not sent."""
        return pack_raw(_check_values(values) / self._to_si)


class LegacyDecoder:
    """Finds samples by their six markers and resynchronises after lost or corrupted bytes.

    ``lost_before`` of the first sample after skipped bytes is ceil(skipped / 96); bytes skipped
    before the first sample ever found (joining a running stream) are not counted as lost.
    """

    def __init__(self, units: LegacyUnits = LegacyUnits()) -> None:
        self.units = units
        self.counters: Counter[str] = Counter(dict.fromkeys(COUNTER_NAMES, 0))
        self._to_si = units.to_si()
        self._buffer = bytearray()
        self._started = False  # a sample has been decoded
        self._skipped = 0  # bytes skipped since the last decoded sample

    @property
    def pending(self) -> int:
        """Bytes kept for the next call: fewer than 96."""
        return len(self._buffer)

    def feed(self, data: bytes, received_s: float) -> list[ImuSample]:
        """Samples completed by ``data``; the start of an incomplete sample is kept."""
        buf = self._buffer
        buf += data
        samples: list[ImuSample] = []
        pos = 0
        while len(buf) - pos >= len(MARKER_BYTES[0]):
            matched = _markers_match(buf, pos)
            if matched and len(buf) - pos < SAMPLE_BYTES:
                break  # wait for the rest of the sample
            if matched:
                samples.append(self._sample(buf, pos, received_s))
                pos += SAMPLE_BYTES
            else:
                pos = self._skip(buf, pos)
        del buf[:pos]
        return samples

    def _sample(self, buf: bytearray, pos: int, received_s: float) -> ImuSample:
        blocks = np.frombuffer(buf, dtype="<f4", count=SAMPLE_BYTES // 4, offset=pos)
        raw = blocks.reshape(len(MARKERS), 4)[:, 1:].reshape(N_VALUES)
        lost = math.ceil(self._skipped / SAMPLE_BYTES) if self._started else 0
        self._started, self._skipped = True, 0
        self.counters["samples"] += 1
        self.counters["lost"] += lost
        values = (raw * self._to_si).astype(np.float32)
        return ImuSample(values=values, received_s=received_s, lost_before=lost)

    def _skip(self, buf: bytearray, pos: int) -> int:
        """Position of the next candidate first marker (or the last 3 bytes, a possible prefix)."""
        found = buf.find(MARKER_BYTES[0], pos + 1)
        new_pos = found if found >= 0 else len(buf) - (len(MARKER_BYTES[0]) - 1)
        if self._started and self._skipped == 0:
            self.counters["resyncs"] += 1  # sync lost: one per episode, however long
        self._skipped += new_pos - pos
        self.counters["bytes_skipped"] += new_pos - pos
        return new_pos


def _markers_match(buf: bytearray, pos: int) -> bool:
    """True when every marker that has arrived so far sits at its offset from ``pos``."""
    end = len(buf)
    for i, marker in enumerate(MARKER_BYTES):
        start = pos + i * BLOCK_BYTES
        if start + 4 > end:
            return True
        if buf[start : start + 4] != marker:
            return False
    return True
