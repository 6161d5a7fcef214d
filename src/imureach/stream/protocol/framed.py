"""Our protocol for new firmware: one versioned, CRC-checked packet per sample, COBS-framed.

Two frame kinds, told apart by their version byte and length (docs/protocol.md):

- version 1, two bands (82-byte packet): header (version u8, blocks u8, seq u16, device_time_us
  u32), 18 float32 values in ``IMU_CHANNELS`` order, CRC-16/CCITT-FALSE over both;
- version 2, three bands (119-byte packet): header (version u8, blocks u16, seq u16,
  device_time_us u32), the same 18 values then the torso's 9 in ``TORSO_CHANNELS`` order, CRC.

All little-endian, SI units. On the wire: COBS(packet) (one byte more) and one 0x00 delimiter.
"""

from __future__ import annotations

import binascii
import struct
from collections import Counter
from dataclasses import dataclass

import numpy as np
from cobs import cobs

from imureach.data.schema import IMU_CHANNELS, TORSO_CHANNELS
from imureach.errors import ImureachError, InputError
from imureach.stream.sample import N_TORSO_VALUES, N_VALUES, ImuSample


@dataclass(frozen=True)
class FrameLayout:
    """One frame kind: its version byte, header and number of float32 values."""

    version: int
    header: struct.Struct  # version, blocks, seq, device_time_us
    n_values: int

    @property
    def all_blocks(self) -> int:
        return (1 << self.n_values // 3) - 1

    @property
    def packet_bytes(self) -> int:
        return self.header.size + 4 * self.n_values + CRC.size

    @property
    def encoded_bytes(self) -> int:
        return self.packet_bytes + 1  # COBS adds exactly one byte to a packet under 254 bytes

    @property
    def frame_bytes(self) -> int:
        return self.encoded_bytes + 1  # with the 0x00 delimiter


CRC = struct.Struct("<H")
TWO_BAND = FrameLayout(1, struct.Struct("<BBHI"), N_VALUES)  # 82-byte packet, 84 bytes on the wire
THREE_BAND = FrameLayout(2, struct.Struct("<BHHI"), N_VALUES + N_TORSO_VALUES)  # 119, 121
LAYOUTS = {layout.version: layout for layout in (TWO_BAND, THREE_BAND)}

VERSION, TORSO_VERSION = TWO_BAND.version, THREE_BAND.version
N_BLOCKS = 6  # bit i of the mask: IMU_CHANNELS[3i : 3i + 3]; bits 6-8: TORSO_CHANNELS
ALL_BLOCKS = TWO_BAND.all_blocks  # 0x3F
TORSO_BLOCKS = THREE_BAND.all_blocks & ~ALL_BLOCKS  # 0x1C0
HEADER = TWO_BAND.header
VALUES = struct.Struct(f"<{N_VALUES}f")
PACKET_BYTES, ENCODED_BYTES, FRAME_BYTES = TWO_BAND.packet_bytes, TWO_BAND.encoded_bytes, TWO_BAND.frame_bytes
TORSO_FRAME_BYTES = THREE_BAND.frame_bytes  # 121
MAX_ENCODED_BYTES = THREE_BAND.encoded_bytes  # 120: a longer frame is dropped at once
SEQ_MODULUS = 1 << 16
TIME_MODULUS_US = 1 << 32  # the device clock wraps every 71.6 min
RESTART_JUMP = SEQ_MODULUS // 2  # a forward jump above this is a device restart
COUNTER_NAMES = ("samples", "bytes_skipped", "resyncs", "crc_errors", "truncated", "bad_frames", "lost", "restarts",
                 "torso_samples", "torso_missing")


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, not reflected): b"123456789" -> 0x29B1."""
    return binascii.crc_hqx(data, 0xFFFF)


_WORDS = {6: "six", 9: "nine"}


def _check_blocks(blocks: int, layout: FrameLayout = THREE_BAND) -> None:
    if isinstance(blocks, int) and 0 <= blocks <= layout.all_blocks:
        return
    all_blocks, count = layout.all_blocks, _WORDS[layout.n_values // 3]
    if layout is TWO_BAND and isinstance(blocks, int) and 0 <= blocks <= THREE_BAND.all_blocks:
        raise InputError(f"blocks 0x{blocks:02X} name the torso's blocks (bits 6-8): give the torso's values "
                         f"for a three-band frame, or a mask from 0 to 0x{all_blocks:02X}")
    raise InputError(f"blocks must be a bit mask from 0 to 0x{all_blocks:02X} (0x{all_blocks:02X} = all {count}), "
                     f"got {blocks!r}")


def _present(blocks: int, n_values: int = N_VALUES) -> np.ndarray:
    """(n_values,) bool: which values the mask carries (IMU_CHANNELS, then TORSO_CHANNELS)."""
    return np.repeat([bool(blocks >> i & 1) for i in range(n_values // 3)], 3)


def channels_of_blocks(blocks: int) -> tuple[str, ...]:
    """The arm bands' IMU_CHANNELS a device sending this mask provides, in order (bits 0-5)."""
    _check_blocks(blocks)
    return tuple(name for name, present in zip(IMU_CHANNELS, _present(blocks)) if present)


def torso_channels_of_blocks(blocks: int) -> tuple[str, ...]:
    """The TORSO_CHANNELS a three-band frame with this mask provides, in order (bits 6-8)."""
    _check_blocks(blocks)
    present = _present(blocks >> N_BLOCKS, N_TORSO_VALUES)
    return tuple(name for name, here in zip(TORSO_CHANNELS, present) if here)


@dataclass(frozen=True)
class Packet:
    """One decoded packet: ``values`` (18,) float32, SI units, NaN for absent blocks; ``torso``
    (9,) float32 likewise for a three-band packet, None for a two-band one."""

    blocks: int
    seq: int
    device_time_us: int
    values: np.ndarray
    torso: np.ndarray | None = None


def _array(values, n: int, what: str) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (n,):
        raise InputError(f"{what} must have shape ({n},), got {values.shape}")
    return values


def pack_packet(values: np.ndarray, seq: int, device_time_us: int, blocks: int = ALL_BLOCKS,
                torso: np.ndarray | None = None) -> bytes:
    """The packet before COBS: two-band (82 bytes), or three-band (119 bytes) where ``torso`` is
    given ((9,) rad/s, m/s^2, uT in TORSO_CHANNELS order). Absent blocks are written as NaN."""
    layout = TWO_BAND if torso is None else THREE_BAND
    _check_blocks(blocks, layout)
    if not 0 <= seq < SEQ_MODULUS or not 0 <= device_time_us < TIME_MODULUS_US:
        raise InputError(f"seq must be in [0, 65536) and device_time_us in [0, 2**32), got {seq}, {device_time_us}")
    sent = _array(values, N_VALUES, "values (IMU_CHANNELS order)")
    if torso is not None:
        sent = np.concatenate([sent, _array(torso, N_TORSO_VALUES, "torso (TORSO_CHANNELS order)")])
    sent = np.where(_present(blocks, layout.n_values), sent, np.nan).astype("<f4")
    body = layout.header.pack(layout.version, blocks, seq, device_time_us) + sent.tobytes()
    return body + CRC.pack(crc16(body))


def encode_frame(values: np.ndarray, seq: int, device_time_us: int, blocks: int = ALL_BLOCKS,
                 torso: np.ndarray | None = None) -> bytes:
    """The bytes on the wire (84, or 121 with a torso): COBS(packet) and the 0x00 delimiter."""
    return cobs.encode(pack_packet(values, seq, device_time_us, blocks, torso)) + b"\x00"


class FrameError(ImureachError, ValueError):
    """A rejected frame; ``counter`` names the counter it is counted under."""

    def __init__(self, counter: str) -> None:
        super().__init__(counter)
        self.counter = counter


def _named_layout(encoded: bytes) -> FrameLayout:
    """The layout the frame's version byte names; two-band for an unknown one. COBS leaves a
    packet's first byte (never 0 in a good packet) at offset 1, after the first code byte."""
    named = encoded[1] if len(encoded) > 1 and encoded[0] >= 2 else VERSION
    return LAYOUTS.get(named, TWO_BAND)


def parse_frame(encoded: bytes) -> Packet:
    """Decode the bytes between two delimiters, or raise FrameError.

    The version byte names the layout (version 1 where it names none). Shorter than that
    layout's encoded packet: ``truncated``, whatever the content. Otherwise a COBS error or a
    decoded length other than the layout's (``bad_frames``), a CRC mismatch (``crc_errors``),
    then an unknown version or mask bits beyond the layout's blocks (``bad_frames``), in that order.
    """
    layout = _named_layout(encoded)
    if len(encoded) < layout.encoded_bytes:
        raise FrameError("truncated")
    try:
        packet = cobs.decode(encoded)
    except cobs.DecodeError:
        raise FrameError("bad_frames") from None
    if len(packet) != layout.packet_bytes:
        raise FrameError("bad_frames")
    body, (crc,) = packet[: -CRC.size], CRC.unpack_from(packet, len(packet) - CRC.size)
    if crc16(body) != crc:
        raise FrameError("crc_errors")
    version, blocks, seq, time_us = layout.header.unpack_from(body)
    if version != layout.version or blocks > layout.all_blocks:
        raise FrameError("bad_frames")
    values = np.frombuffer(body, dtype="<f4", offset=layout.header.size).astype(np.float32)
    values[~_present(blocks, layout.n_values)] = np.nan
    torso = values[N_VALUES:] if layout is THREE_BAND else None
    return Packet(blocks=blocks, seq=seq, device_time_us=time_us, values=values[:N_VALUES], torso=torso)


class FramedEncoder:
    """What new firmware sends; ``seq`` and the microsecond clock wrap as on the device. A mask
    with torso bits (6-8) needs the torso's values with every sample."""

    def __init__(self, blocks: int = ALL_BLOCKS) -> None:
        _check_blocks(blocks)
        self.blocks = blocks

    def encode(self, values: np.ndarray, seq: int, device_time_s: float, torso: np.ndarray | None = None) -> bytes:
        """84 bytes for (18,) values in rad/s, m/s^2, uT, a running ``seq`` and device time in s;
        121 bytes (a three-band frame) where ``torso`` gives the torso band's (9,) values."""
        time_us = round(device_time_s * 1e6) % TIME_MODULUS_US
        return encode_frame(values, seq % SEQ_MODULUS, time_us, self.blocks, torso)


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
    of a decoded frame (its 83 or 120 bytes and delimiter) is counted in ``bytes_skipped``. A
    three-band frame gives a sample with ``torso`` (NaN for the blocks its mask lacks, counted in
    ``torso_missing``), a two-band frame one with ``torso`` None.
    """

    def __init__(self) -> None:
        self.counters: Counter[str] = Counter(dict.fromkeys(COUNTER_NAMES, 0))
        self.blocks: int | None = None
        self._pending = bytearray()  # bytes since the last delimiter, at most 120
        self._joined = False  # the first delimiter has been seen
        self._overflow = False  # the current frame grew past 120 bytes: drop to the next delimiter
        self._in_sync = False  # the last frame was good
        self._timeline = _Timeline(self.counters)

    @property
    def pending(self) -> int:
        """Bytes kept for the next call: at most 120."""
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
        if len(self._pending) + len(chunk) <= MAX_ENCODED_BYTES:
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
        if packet.torso is not None:
            self.counters["torso_samples"] += 1
            self.counters["torso_missing"] += packet.blocks & TORSO_BLOCKS != TORSO_BLOCKS
        return ImuSample(values=packet.values, received_s=received_s, seq=packet.seq, device_time_s=device_time_s,
                         lost_before=lost, torso=packet.torso)
