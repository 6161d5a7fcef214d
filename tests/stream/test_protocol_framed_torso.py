"""Three-band frames (version 2) of the framed protocol: exact bytes, the torso's blocks, a torso that
drops out mid-stream, damaged frames, and streams that mix both frame kinds."""

from __future__ import annotations

import json
import re
import struct
from importlib import resources

import numpy as np
import pytest
from cobs import cobs
from hypothesis import given, settings
from hypothesis import strategies as st

from imureach.data.schema import TORSO_CHANNELS
from imureach.errors import InputError
from imureach.stream.protocol.framed import (
    CRC,
    FRAME_BYTES,
    TORSO_FRAME_BYTES,
    FramedDecoder,
    FramedEncoder,
    crc16,
    encode_frame,
    pack_packet,
    torso_channels_of_blocks,
)

THREE_BAND_HEADER = struct.Struct("<BHHI")


def torso_vectors() -> list[dict]:
    text = resources.files("imureach.stream.protocol").joinpath("test_vectors.json").read_text()
    return [v for v in json.loads(text)["framed"] if "torso" in v]


def floats(values) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def decode(data: bytes, splits: list[int] | None = None) -> tuple[FramedDecoder, list]:
    decoder = FramedDecoder()
    cuts = [0, *sorted({s % (len(data) + 1) for s in splits or []}), len(data)]
    samples = [s for a, b in zip(cuts, cuts[1:]) for s in decoder.feed(data[a:b], float(b))]
    c = decoder.counters  # every byte: in a decoded frame of either kind, skipped, or pending
    frames_in = FRAME_BYTES * (c["samples"] - c["torso_samples"]) + TORSO_FRAME_BYTES * c["torso_samples"]
    assert frames_in + c["bytes_skipped"] + decoder.pending == len(data)
    return decoder, samples


def three_band(n: int, seed: int = 0, blocks=None) -> tuple[list[bytes], np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    values, torso = rng.uniform(-50, 50, (n, 18)), rng.uniform(-50, 50, (n, 9))
    blocks = [0x1FF] * n if blocks is None else blocks
    data = [encode_frame(v, i, 16667 * i, b, t) for i, (v, t, b) in enumerate(zip(values, torso, blocks))]
    return data, values.astype(np.float32), torso.astype(np.float32)


def errors(decoder: FramedDecoder) -> dict[str, int]:
    return {k: decoder.counters[k] for k in ("crc_errors", "truncated", "bad_frames", "resyncs")}


def with_packet(packet: bytes) -> bytes:
    return cobs.encode(packet) + b"\x00"


def packet_with(header: struct.Struct, version: int, blocks: int, n_values: int) -> bytes:
    """A packet with a correct CRC, whatever its header and length say."""
    body = header.pack(version, blocks, 0, 0) + np.zeros(n_values, "<f4").tobytes()
    return body + CRC.pack(crc16(body))


# -- exact bytes --------------------------------------------------------------------------------


@pytest.mark.parametrize("index", range(4))
def test_torso_vector_bytes_and_decoding(index):
    vector = torso_vectors()[index]
    values, torso, blocks = floats(vector["values"]), floats(vector["torso"]), vector["blocks"]
    seq, time_us, data = vector["seq"], vector["device_time_us"], bytes.fromhex(vector["hex"])
    assert encode_frame(values, seq, time_us, blocks, torso) == data
    assert FramedEncoder(blocks).encode(values, seq, time_us / 1e6, torso=torso) == data
    assert len(data) == TORSO_FRAME_BYTES and data.index(0) == TORSO_FRAME_BYTES - 1
    decoder, [sample] = decode(data)
    np.testing.assert_array_equal(sample.values, values.astype(np.float32))
    np.testing.assert_array_equal(sample.torso, torso.astype(np.float32))
    assert sample.torso.dtype == np.float32 and sample.torso.shape == (9,)
    assert (sample.seq, sample.device_time_s, decoder.blocks) == (seq, time_us / 1e6, blocks)


def test_torso_vectors_cover_a_whole_torso_a_dropped_one_and_a_partial_one():
    masks = [v["blocks"] >> 6 for v in torso_vectors()]
    assert 0b111 in masks and 0 in masks and any(0 < m < 0b111 for m in masks)
    assert any(v["seq"] == 0 and not any(v["values"] + v["torso"]) for v in torso_vectors())


def test_three_band_packet_layout():
    packet = pack_packet(np.arange(18.0), seq=0x1234, device_time_us=0x89ABCDEF, blocks=0x1FF,
                         torso=np.arange(18.0, 27.0))
    assert len(packet) == 119
    assert packet[:9] == bytes.fromhex("02ff013412efcdab89")  # version 2, mask u16, seq, clock
    np.testing.assert_array_equal(np.frombuffer(packet[9:117], "<f4"), np.arange(27.0))
    assert int.from_bytes(packet[117:], "little") == crc16(packet[:117])


def test_two_band_frames_are_unchanged_by_a_torso_left_out():
    values = np.arange(18.0)
    assert encode_frame(values, 5, 100) == encode_frame(values, 5, 100, 0x3F, None)
    assert len(encode_frame(values, 5, 100)) == FRAME_BYTES
    _, [sample] = decode(encode_frame(values, 5, 100))
    assert sample.torso is None


# -- the torso's blocks -------------------------------------------------------------------------


def test_torso_dropping_out_mid_stream_keeps_the_samples_and_counts_the_gap():
    blocks = [0x1FF] * 4 + [0x03F] * 3 + [0x0FF] + [0x1FF] * 2  # then back, with one frame without its mag
    data, values, torso = three_band(10, blocks=blocks)
    decoder, samples = decode(b"".join(data))
    assert [s.seq for s in samples] == list(range(10)) and all(s.lost_before == 0 for s in samples)
    np.testing.assert_array_equal(np.array([s.values for s in samples]), values)
    got = np.array([s.torso for s in samples])
    np.testing.assert_array_equal(got[[0, 1, 2, 3, 8, 9]], torso[[0, 1, 2, 3, 8, 9]])
    assert np.isnan(got[4:7]).all()
    np.testing.assert_array_equal(got[7, :6], torso[7, :6])
    assert np.isnan(got[7, 6:]).all()
    assert decoder.counters["torso_missing"] == 4 and decoder.counters["torso_samples"] == 10
    assert errors(decoder) == {"crc_errors": 0, "truncated": 0, "bad_frames": 0, "resyncs": 0}


def test_a_stream_may_mix_two_and_three_band_frames():
    values = np.random.default_rng(1).uniform(-5, 5, (3, 18)).astype(np.float32)
    torso = np.full(9, 0.5)
    data = encode_frame(values[0], 0, 0) + encode_frame(values[1], 1, 10, 0x1FF, torso) + encode_frame(values[2], 2, 20)
    decoder, samples = decode(data, splits=[1, 90, 200])
    np.testing.assert_array_equal(np.array([s.values for s in samples]), values)
    assert samples[0].torso is None and samples[2].torso is None and (samples[1].torso == 0.5).all()
    assert decoder.blocks == 0x3F and decoder.counters["torso_samples"] == 1
    assert decoder.counters["torso_missing"] == 0  # a two-band frame has no torso to miss


def test_torso_channels_of_blocks():
    assert torso_channels_of_blocks(0x1FF) == TORSO_CHANNELS
    assert torso_channels_of_blocks(0x3F) == ()
    assert torso_channels_of_blocks(0x0C7) == TORSO_CHANNELS[:6]
    with pytest.raises(InputError, match=re.escape("from 0 to 0x1FF (0x1FF = all nine), got 512")):
        torso_channels_of_blocks(0x200)


@settings(max_examples=60, deadline=None)
@given(
    kinds=st.lists(st.booleans(), min_size=1, max_size=6),  # True: a three-band frame
    masks=st.lists(st.integers(0, 0x1FF), min_size=6, max_size=6),
    values=st.lists(st.floats(width=32), min_size=27, max_size=27),
    splits=st.lists(st.integers(0, 800), max_size=12),
)
def test_round_trip_of_mixed_frames_at_any_split(kinds, masks, values, splits):
    values = np.array(values, dtype=np.float32)
    encoder = FramedEncoder(0x1FF)
    data = b""
    for i, torso in enumerate(kinds):
        encoder.blocks = masks[i] if torso else masks[i] & 0x3F
        data += encoder.encode(values[:18], i, i / 60, torso=values[18:] if torso else None)
    decoder, samples = decode(data, splits)
    assert [s.seq for s in samples] == list(range(len(kinds)))
    for sample, torso, mask in zip(samples, kinds, masks):
        present = np.repeat([bool(mask >> b & 1) for b in range(9)], 3)
        np.testing.assert_array_equal(sample.values, np.where(present[:18], values[:18], np.nan))
        if torso:
            np.testing.assert_array_equal(sample.torso, np.where(present[18:], values[18:], np.nan))
        else:
            assert sample.torso is None
    assert decoder.counters["torso_missing"] == sum(t and m >> 6 != 7 for t, m in zip(kinds, masks))


# -- damaged frames -----------------------------------------------------------------------------


@pytest.mark.hostile("serial fault")
def test_flipped_bit_in_a_three_band_frame_is_a_crc_error():
    good, _, _ = three_band(4)
    packet = bytearray(cobs.decode(good[1][:-1]))
    packet[100] ^= 0x01  # in the torso's values
    decoder, samples = decode(good[0] + with_packet(bytes(packet)) + b"".join(good[2:]))
    assert [s.seq for s in samples] == [0, 2, 3] and samples[1].lost_before == 1
    assert errors(decoder) == {"crc_errors": 1, "truncated": 0, "bad_frames": 0, "resyncs": 1}


@pytest.mark.hostile("serial fault")
@pytest.mark.parametrize("kept", [40, 83, 100, 119])
def test_three_band_frame_cut_short_is_truncated(kept):
    good, _, _ = three_band(3)
    decoder, samples = decode(good[0] + good[1][:kept] + b"\x00" + good[2])
    assert [s.seq for s in samples] == [0, 2] and samples[1].lost_before == 1
    assert errors(decoder) == {"crc_errors": 0, "truncated": 1, "bad_frames": 0, "resyncs": 1}


@pytest.mark.hostile("serial fault")
def test_lost_delimiter_between_three_band_frames_is_one_bad_frame():
    good, _, _ = three_band(4)
    decoder, samples = decode(good[0] + good[1][:-1] + b"".join(good[2:]))
    assert [s.seq for s in samples] == [0, 3] and samples[1].lost_before == 2
    assert errors(decoder) == {"crc_errors": 0, "truncated": 0, "bad_frames": 1, "resyncs": 1}


@pytest.mark.hostile("serial fault")
def test_joining_mid_three_band_frame_is_silent():
    good, _, _ = three_band(3)
    decoder, samples = decode(b"".join(good)[50:])
    assert [s.seq for s in samples] == [1, 2]
    assert decoder.counters["bytes_skipped"] == TORSO_FRAME_BYTES - 50
    assert errors(decoder) == {"crc_errors": 0, "truncated": 0, "bad_frames": 0, "resyncs": 0}


@pytest.mark.hostile("serial fault")
@pytest.mark.parametrize("packet, counter", [
    (packet_with(struct.Struct("<BBHI"), 2, 0x3F, 18), "truncated"),  # says three bands, has two bands' length
    (packet_with(THREE_BAND_HEADER, 1, 0x1FF, 27), "bad_frames"),  # says two bands, has three bands' length
    (packet_with(THREE_BAND_HEADER, 2, 0x200, 27), "bad_frames"),  # a mask bit beyond the torso's
    (packet_with(THREE_BAND_HEADER, 3, 0x1FF, 27), "bad_frames"),  # an unknown version
])
def test_frames_whose_version_and_length_disagree_are_rejected(packet, counter):
    good, _, _ = three_band(2)
    decoder, samples = decode(good[0] + with_packet(packet) + good[1])
    assert [s.seq for s in samples] == [0, 1]
    assert errors(decoder)[counter] == 1 and sum(errors(decoder).values()) == 2  # and one resync


# -- encoding errors ----------------------------------------------------------------------------


def test_a_torso_mask_without_the_torso_is_refused():
    message = ("blocks 0x1FF name the torso's blocks (bits 6-8): give the torso's values for a three-band frame, "
               "or a mask from 0 to 0x3F")
    with pytest.raises(InputError, match=re.escape(message)):
        FramedEncoder(0x1FF).encode(np.zeros(18), 0, 0.0)
    with pytest.raises(InputError, match=re.escape("torso (TORSO_CHANNELS order) must have shape (9,), got (18,)")):
        encode_frame(np.zeros(18), 0, 0, 0x1FF, torso=np.zeros(18))
    with pytest.raises(InputError, match=re.escape("from 0 to 0x1FF (0x1FF = all nine), got 1024")):
        FramedEncoder(0x400)
