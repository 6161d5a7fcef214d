"""Our protocol for new firmware: one versioned, CRC-checked packet per sample, COBS-framed.

Packet (82 bytes): header (version u8, blocks u8, seq u16, device_time_us u32), 18 float32 values
in ``IMU_CHANNELS`` order and SI units, CRC-16/CCITT-FALSE over both, all little-endian. On the
wire: COBS(packet) (83 bytes) and one 0x00 delimiter. See docs/protocol.md for the policies.
"""

from __future__ import annotations

import binascii
import struct
from collections import Counter
from dataclasses import dataclass

import numpy as np
from cobs import cobs

from imureach.data.schema import IMU_CHANNELS
from imureach.errors import ImureachError, InputError
from imureach.stream.sample import N_VALUES, ImuSample

VERSION = 1
N_BLOCKS = 6  # bit i of the mask: IMU_CHANNELS[3i : 3i + 3]
ALL_BLOCKS = (1 << N_BLOCKS) - 1  # 0x3F
HEADER = struct.Struct("<BBHI")  # version, blocks, seq, device_time_us
VALUES = struct.Struct(f"<{N_VALUES}f")
CRC = struct.Struct("<H")
PACKET_BYTES = HEADER.size + VALUES.size + CRC.size  # 82
ENCODED_BYTES = PACKET_BYTES + 1  # COBS adds exactly one byte to a packet under 254 bytes
FRAME_BYTES = ENCODED_BYTES + 1  # with the 0x00 delimiter: 84
SEQ_MODULUS = 1 << 16
TIME_MODULUS_US = 1 << 32  # the device clock wraps every 71.6 min
RESTART_JUMP = SEQ_MODULUS // 2  # a forward jump above this is a device restart
COUNTER_NAMES = ("samples", "bytes_skipped", "resyncs", "crc_errors", "truncated", "bad_frames", "lost", "restarts")


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, not reflected): b"123456789" -> 0x29B1."""
    return binascii.crc_hqx(data, 0xFFFF)


def _check_blocks(blocks: int) -> None:
    if not isinstance(blocks, int) or not 0 <= blocks <= ALL_BLOCKS:
        raise InputError(f"blocks must be a bit mask from 0 to 0x{ALL_BLOCKS:02X} (0x3F = all six), got {blocks!r}")


def _present(blocks: int) -> np.ndarray:
    """(18,) bool: which IMU_CHANNELS the mask carries."""
    return np.repeat([bool(blocks >> i & 1) for i in range(N_BLOCKS)], 3)


def channels_of_blocks(blocks: int) -> tuple[str, ...]:
    """The IMU_CHANNELS a device sending this mask provides, in order."""
    _check_blocks(blocks)
    return tuple(name for name, present in zip(IMU_CHANNELS, _present(blocks)) if present)


@dataclass(frozen=True)
class Packet:
    """One decoded packet; ``values`` is (18,) float32, SI units, NaN for absent blocks."""

    blocks: int
    seq: int
    device_time_us: int
    values: np.ndarray


def pack_packet(values: np.ndarray, seq: int, device_time_us: int, blocks: int = ALL_BLOCKS) -> bytes:
    """The 82-byte packet before COBS; absent blocks are written as NaN (0x7FC00000)."""
    _check_blocks(blocks)
    if not 0 <= seq < SEQ_MODULUS or not 0 <= device_time_us < TIME_MODULUS_US:
        raise InputError(f"seq must be in [0, 65536) and device_time_us in [0, 2**32), got {seq}, {device_time_us}")
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (N_VALUES,):
        raise InputError(f"values must have shape ({N_VALUES},) in IMU_CHANNELS order, got {values.shape}")
    sent = np.where(_present(blocks), values, np.nan).astype("<f4")
    body = HEADER.pack(VERSION, blocks, seq, device_time_us) + sent.tobytes()
    return body + CRC.pack(crc16(body))


def encode_frame(values: np.ndarray, seq: int, device_time_us: int, blocks: int = ALL_BLOCKS) -> bytes:
    """The 84 bytes on the wire: COBS(packet) and the 0x00 delimiter."""
    return cobs.encode(pack_packet(values, seq, device_time_us, blocks)) + b"\x00"


class FrameError(ImureachError, ValueError):
    """A rejected frame; ``counter`` names the counter it is counted under."""

    def __init__(self, counter: str) -> None:
        super().__init__(counter)
        self.counter = counter


def parse_frame(encoded: bytes) -> Packet:
    """Decode the bytes between two delimiters, or raise FrameError.

    Shorter than 83 bytes: ``truncated``, whatever the content. Otherwise a COBS error, a decoded
    length other than 82, a CRC mismatch (``crc_errors``), then a version other than 1 or a mask
    with bits above bit 5 set (``bad_frames``) are checked in that order.
    """
    if len(encoded) < ENCODED_BYTES:
        raise FrameError("truncated")
    try:
        packet = cobs.decode(encoded)
    except cobs.DecodeError:
        raise FrameError("bad_frames") from None
    if len(packet) != PACKET_BYTES:
        raise FrameError("bad_frames")
    body, (crc,) = packet[: -CRC.size], CRC.unpack_from(packet, len(packet) - CRC.size)
    if crc16(body) != crc:
        raise FrameError("crc_errors")
    version, blocks, seq, time_us = HEADER.unpack_from(body)
    if version != VERSION or blocks > ALL_BLOCKS:
        raise FrameError("bad_frames")
    values = np.frombuffer(body, dtype="<f4", offset=HEADER.size).astype(np.float32)
    values[~_present(blocks)] = np.nan
    return Packet(blocks=blocks, seq=seq, device_time_us=time_us, values=values)


class FramedEncoder:
    """What new firmware sends; ``seq`` and the microsecond clock wrap as on the device."""

    def __init__(self, blocks: int = ALL_BLOCKS) -> None:
        _check_blocks(blocks)
        self.blocks = blocks

    def encode(self, values: np.ndarray, seq: int, device_time_s: float) -> bytes:
        """84 bytes for (18,) values in rad/s, m/s^2, uT, a running ``seq`` and device time in s."""
        time_us = round(device_time_s * 1e6) % TIME_MODULUS_US
        return encode_frame(values, seq % SEQ_MODULUS, time_us, self.blocks)


class _Timeline:
    """Sequence gaps, restarts and the unwrapped device clock of consecutive good frames."""

    def __init__(self, counters: Counter[str]) -> None:
        self._counters = counters
        self._last_seq: int | None = None
        self._last_time_us = 0
        self._wraps_us = 0  # 2**32 per clock wrap since the (re)start

    def step(self, seq: int, time_us: int) -> tuple[int, float]:
        """(lost_before, device_time_s) for the next good frame."""
        lost = 0
        if self._last_seq is not None:
            lost = (seq - self._last_seq - 1) % SEQ_MODULUS
            if lost >= RESTART_JUMP:  # went backwards, repeated or jumped too far: a new device run
                self._counters["restarts"] += 1
                lost, self._wraps_us = 0, 0
            elif time_us < self._last_time_us:
                self._wraps_us += TIME_MODULUS_US
        self._last_seq, self._last_time_us = seq, time_us
        return lost, (self._wraps_us + time_us) / 1e6


class FramedDecoder:
    """Splits the stream on 0x00, checks each frame and turns good ones into samples.

    ``blocks`` is the last good frame's mask (None before the first). Every byte that is not part
    of a decoded frame (its 83 bytes and delimiter) is counted in ``bytes_skipped``.
    """

    def __init__(self) -> None:
        self.counters: Counter[str] = Counter(dict.fromkeys(COUNTER_NAMES, 0))
        self.blocks: int | None = None
        self._pending = bytearray()  # bytes since the last delimiter, at most 83
        self._joined = False  # the first delimiter has been seen
        self._overflow = False  # the current frame grew past 83 bytes: drop to the next delimiter
        self._in_sync = False  # the last frame was good
        self._timeline = _Timeline(self.counters)

    @property
    def pending(self) -> int:
        """Bytes kept for the next call: at most 83."""
        return len(self._pending)

    def feed(self, data: bytes, received_s: float) -> list[ImuSample]:
        """Samples of the frames that ``data`` completes; the rest is kept for the next call."""
        data = bytes(data)
        samples: list[ImuSample] = []
        start = 0
        while (end := data.find(b"\x00", start)) >= 0:
            self._append(data[start:end])
            sample = self._end_frame(received_s)
            if sample is not None:
                samples.append(sample)
            start = end + 1
        self._append(data[start:])
        return samples

    def _append(self, chunk: bytes) -> None:
        if self._overflow:
            self.counters["bytes_skipped"] += len(chunk)
            return
        if len(self._pending) + len(chunk) <= ENCODED_BYTES:
            self._pending += chunk
            return
        if self._joined:
            self._reject("bad_frames")
        self.counters["bytes_skipped"] += len(self._pending) + len(chunk)
        self._pending.clear()
        self._overflow = True

    def _end_frame(self, received_s: float) -> ImuSample | None:
        encoded, joining = bytes(self._pending), not self._joined
        self._pending.clear()
        self._joined = True
        if self._overflow or not encoded:
            self._overflow = False
            self.counters["bytes_skipped"] += 1
            return None
        try:
            packet = parse_frame(encoded)
        except FrameError as error:
            if not joining:  # a fragment before the first delimiter is the tail of a frame
                self._reject(error.counter)
            self.counters["bytes_skipped"] += len(encoded) + 1
            return None
        return self._sample(packet, received_s)

    def _reject(self, counter: str) -> None:
        self.counters[counter] += 1
        if self._in_sync:
            self.counters["resyncs"] += 1
        self._in_sync = False

    def _sample(self, packet: Packet, received_s: float) -> ImuSample:
        lost, device_time_s = self._timeline.step(packet.seq, packet.device_time_us)
        self.blocks, self._in_sync = packet.blocks, True
        self.counters["samples"] += 1
        self.counters["lost"] += lost
        return ImuSample(
            values=packet.values, received_s=received_s, seq=packet.seq, device_time_s=device_time_s, lost_before=lost
        )
