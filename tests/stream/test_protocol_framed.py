"""The COBS-framed protocol: exact bytes, frame checks, sequence gaps, clock unwrapping; the registry."""

from __future__ import annotations

import importlib.util
import itertools
import json
import re
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from cobs import cobs
from hypothesis import given, settings
from hypothesis import strategies as st

from imureach.data.schema import IMU_CHANNELS
from imureach.stream.protocol import PROTOCOLS, LegacyUnits, make_decoder, make_encoder
from imureach.stream.protocol.framed import (
    CRC,
    FRAME_BYTES,
    HEADER,
    MAX_ENCODED_BYTES,
    PACKET_BYTES,
    TORSO_FRAME_BYTES,
    FramedDecoder,
    FramedEncoder,
    channels_of_blocks,
    crc16,
    encode_frame,
    pack_packet,
)

ROOT = Path(__file__).resolve().parents[2]
TIME_WRAP = 1 << 32


def vectors() -> dict:
    return json.loads(resources.files("imureach.stream.protocol").joinpath("test_vectors.json").read_text())


def values_of(vector: dict) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in vector["values"]], dtype=np.float64)


def frames(n: int, seed: int = 0, seqs=None, times_us=None) -> list[bytes]:
    values = np.random.default_rng(seed).uniform(-50, 50, (n, 18))
    seqs = range(n) if seqs is None else seqs
    times_us = [16667 * i for i in range(n)] if times_us is None else times_us
    return [encode_frame(v, s, t) for v, s, t in zip(values, seqs, times_us)]


def feed_all(decoder, data: bytes, splits: list[int] | None = None) -> list:
    cuts = [0, *sorted({s % (len(data) + 1) for s in splits or []}), len(data)]
    samples = []
    for start, end in itertools.pairwise(cuts):
        samples += decoder.feed(data[start:end], received_s=float(end))
    return samples


def decode(data: bytes, splits: list[int] | None = None) -> tuple[FramedDecoder, list]:
    decoder = FramedDecoder()
    samples = feed_all(decoder, data, splits)
    assert accounted(decoder) == len(data)  # every byte fed is in a decoded frame, skipped, or kept for the next call
    return decoder, samples


def accounted(decoder: FramedDecoder) -> int:
    """Bytes in decoded two- and three-band frames, skipped and pending."""
    c = decoder.counters
    frames_in = FRAME_BYTES * (c["samples"] - c["torso_samples"]) + TORSO_FRAME_BYTES * c["torso_samples"]
    return frames_in + c["bytes_skipped"] + decoder.pending


def errors(decoder: FramedDecoder) -> dict[str, int]:
    return {k: v for k, v in decoder.counters.items() if k in ("crc_errors", "truncated", "bad_frames", "resyncs")}


def with_packet(packet: bytes) -> bytes:
    return cobs.encode(packet) + b"\x00"


def packet_with(version: int = 1, blocks: int = 0x3F, seq: int = 0, values=None) -> bytes:
    """A packet with a correct CRC, whatever its header says."""
    values = np.zeros(18, "<f4") if values is None else np.asarray(values, "<f4")
    body = HEADER.pack(version, blocks, seq, 0) + values.tobytes()
    return body + CRC.pack(crc16(body))


# -- exact bytes --------------------------------------------------------------------------------


def test_crc_check_value():
    assert crc16(b"123456789") == 0x29B1


@pytest.mark.parametrize("index", range(4))
def test_vector_bytes_and_decoding(index):
    vector = vectors()["framed"][index]
    values, seq, time_us, blocks = values_of(vector), vector["seq"], vector["device_time_us"], vector["blocks"]
    data = bytes.fromhex(vector["hex"])
    assert encode_frame(values, seq, time_us, blocks) == data
    assert FramedEncoder(blocks).encode(values, seq, time_us / 1e6) == data
    assert len(data) == FRAME_BYTES and data.index(0) == FRAME_BYTES - 1
    assert len(cobs.decode(data[:-1])) == PACKET_BYTES
    decoder, [sample] = decode(data)
    np.testing.assert_array_equal(sample.values, values.astype(np.float32))
    assert (sample.seq, sample.device_time_s, sample.lost_before, decoder.blocks) == (seq, time_us / 1e6, 0, blocks)


def test_vectors_cover_zero_bytes_and_absent_blocks():
    framed = vectors()["framed"]
    assert any(v["seq"] == 0 and not any(v["values"]) for v in framed)
    assert any(v["blocks"] != 0x3F and None in v["values"] for v in framed)
    assert len(vectors()["legacy"]) >= 3 and len(framed) >= 3


def test_packet_layout():
    packet = pack_packet(np.arange(18.0), seq=0x1234, device_time_us=0x89ABCDEF, blocks=0x3F)
    assert packet[:8] == bytes.fromhex("013f3412efcdab89")
    np.testing.assert_array_equal(np.frombuffer(packet[8:80], "<f4"), np.arange(18.0))
    assert int.from_bytes(packet[80:], "little") == crc16(packet[:80])


def test_vector_file_matches_generator_and_docs():
    path = ROOT / "benchmarks" / "make_protocol_vectors.py"
    spec = importlib.util.spec_from_file_location("make_protocol_vectors", path)
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    stored = resources.files("imureach.stream.protocol").joinpath("test_vectors.json").read_text()
    assert generator.render(generator.build_vectors()) == stored
    docs = re.sub(r"\s", "", (ROOT / "docs" / "protocol.md").read_text())
    for vector in [*vectors()["legacy"], *vectors()["framed"]]:
        assert vector["hex"] in docs


# -- round trip ---------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    values=st.lists(st.lists(st.floats(width=32), min_size=18, max_size=18), min_size=1, max_size=5),
    seq0=st.integers(0, 65535),
    time0_us=st.integers(0, TIME_WRAP - 1),
    step_us=st.integers(0, 1 << 31),
    blocks=st.integers(0, 0x3F),
    splits=st.lists(st.integers(0, 500), max_size=12),
)
def test_round_trip_at_any_split(values, seq0, time0_us, step_us, blocks, splits):
    values = np.array(values, dtype=np.float32)
    times_us = [time0_us + i * step_us for i in range(len(values))]
    encoder = FramedEncoder(blocks)
    data = b"".join(encoder.encode(v, seq0 + i, t / 1e6) for i, (v, t) in enumerate(zip(values, times_us)))
    decoder, samples = decode(data, splits)
    expected = np.where(np.repeat([bool(blocks >> i & 1) for i in range(6)], 3), values, np.nan)
    np.testing.assert_array_equal(np.array([s.values for s in samples]), expected)
    assert [s.seq for s in samples] == [(seq0 + i) % 65536 for i in range(len(values))]
    assert [s.device_time_s for s in samples] == [t / 1e6 for t in times_us]
    assert [s.lost_before for s in samples] == [0] * len(values)
    assert decoder.blocks == blocks and decoder.counters["samples"] == len(values)


# -- damaged frames -----------------------------------------------------------------------------


@pytest.mark.hostile("serial fault")
def test_flipped_bit_is_a_crc_error_and_the_next_frame_decodes():
    good = frames(5)
    packet = bytearray(cobs.decode(good[2][:-1]))
    packet[30] ^= 0x10
    decoder, samples = decode(b"".join(good[:2]) + with_packet(bytes(packet)) + b"".join(good[3:]))
    assert [s.seq for s in samples] == [0, 1, 3, 4] and [s.lost_before for s in samples] == [0, 0, 1, 0]
    assert errors(decoder) == {"crc_errors": 1, "truncated": 0, "bad_frames": 0, "resyncs": 1}
    assert decoder.counters["lost"] == 1


@pytest.mark.hostile("serial fault")
def test_frame_cut_short_by_a_delimiter_is_truncated():
    good = frames(4)
    decoder, samples = decode(good[0] + good[1][:40] + b"\x00" + b"".join(good[2:]))
    assert [s.seq for s in samples] == [0, 2, 3] and samples[1].lost_before == 1
    assert errors(decoder) == {"crc_errors": 0, "truncated": 1, "bad_frames": 0, "resyncs": 1}


@pytest.mark.hostile("serial fault")
def test_lost_delimiter_merges_frames_into_one_bad_frame():
    good = frames(4)
    decoder, samples = decode(good[0] + good[1][:40] + b"".join(good[2:]))
    assert [s.seq for s in samples] == [0, 3] and samples[1].lost_before == 2
    assert errors(decoder) == {"crc_errors": 0, "truncated": 0, "bad_frames": 1, "resyncs": 1}


@pytest.mark.hostile("serial fault")
def test_cobs_garbage_is_a_bad_frame():
    garbage = b"\x54" + b"\x01" * 82 + b"\x00"  # the first code byte points past the frame's end
    decoder, samples = decode(frames(1)[0] + garbage + frames(2)[1])
    assert [s.seq for s in samples] == [0, 1]
    assert errors(decoder) == {"crc_errors": 0, "truncated": 0, "bad_frames": 1, "resyncs": 1}


@pytest.mark.hostile("serial fault")
@pytest.mark.parametrize("packet", [packet_with(version=3), packet_with(blocks=0x40)])
def test_unknown_version_or_mask_bits_are_bad_frames(packet):
    decoder, samples = decode(frames(1)[0] + with_packet(packet))
    assert len(samples) == 1 and errors(decoder)["bad_frames"] == 1


@pytest.mark.hostile("serial fault")
def test_joining_mid_frame_is_silent():
    decoder, samples = decode(b"".join(frames(3))[30:])
    assert [s.seq for s in samples] == [1, 2] and samples[0].lost_before == 0
    assert decoder.counters["bytes_skipped"] == FRAME_BYTES - 30
    assert errors(decoder) == {"crc_errors": 0, "truncated": 0, "bad_frames": 0, "resyncs": 0}


@pytest.mark.hostile("serial fault")
def test_first_frame_is_kept_when_the_stream_starts_on_a_boundary():
    _, samples = decode(b"".join(frames(3)), splits=[1, 2, 83])
    assert [s.seq for s in samples] == [0, 1, 2]


@pytest.mark.hostile("serial fault")
def test_empty_frames_are_skipped_silently():
    good = frames(2)
    decoder, samples = decode(b"\x00" + good[0] + b"\x00\x00" + good[1])
    assert len(samples) == 2 and decoder.counters["bytes_skipped"] == 3 and decoder.counters["resyncs"] == 0


# -- sequence and clock -------------------------------------------------------------------------


def lost_of(seqs: list[int]) -> tuple[FramedDecoder, list[int]]:
    decoder, samples = decode(b"".join(frames(len(seqs), seqs=seqs)))
    assert [s.seq for s in samples] == seqs
    return decoder, [s.lost_before for s in samples]


@pytest.mark.hostile("serial fault")
def test_sequence_gap():
    decoder, lost = lost_of([10, 11, 15, 16])
    assert lost == [0, 0, 3, 0] and decoder.counters["lost"] == 3


@pytest.mark.hostile("serial fault")
def test_sequence_wrap():
    decoder, lost = lost_of([65534, 65535, 0, 1, 3])
    assert lost == [0, 0, 0, 0, 1] and decoder.counters["restarts"] == 0


@pytest.mark.hostile("serial fault")
def test_gap_across_the_wrap():
    assert lost_of([65534, 2])[1] == [0, 3]


@pytest.mark.hostile("serial fault")
@pytest.mark.parametrize("jump, lost, restarts", [(32768, 32767, 0), (32769, 0, 1), (0, 0, 1), (-5, 0, 1)])
def test_large_jumps_backwards_or_repeats_are_restarts(jump, lost, restarts):
    decoder, lost_before = lost_of([100, (100 + jump) % 65536])
    assert lost_before == [0, lost] and decoder.counters["restarts"] == restarts


def test_restart_starts_the_clock_again():
    seqs, times_us = [500, 501, 0, 1], [TIME_WRAP - 10, 6, 2000, 4000]  # wraps, then the device reboots
    _, samples = decode(b"".join(frames(4, seqs=seqs, times_us=times_us)))
    assert [s.device_time_s for s in samples] == [(TIME_WRAP - 10) / 1e6, (TIME_WRAP + 6) / 1e6, 0.002, 0.004]


def test_device_clock_unwraps_across_several_wraps():
    step = (1 << 31) + 1
    times_us = [(i * step) % TIME_WRAP for i in range(8)]
    _, samples = decode(b"".join(frames(8, times_us=times_us)))
    times = [s.device_time_s for s in samples]
    assert times == [i * step / 1e6 for i in range(8)]
    assert all(b > a for a, b in itertools.pairwise(times))


def test_encoder_wraps_seq_and_clock():
    data = FramedEncoder().encode(np.zeros(18), seq=65536 + 7, device_time_s=(TIME_WRAP + 25) / 1e6)
    _, [sample] = decode(data)
    assert sample.seq == 7 and sample.device_time_s == 25e-6


# -- blocks -------------------------------------------------------------------------------------


def test_absent_blocks_decode_as_nan_and_set_the_mask():
    values = np.arange(1.0, 19.0)
    decoder, [sample] = decode(FramedEncoder(blocks=0x07).encode(values, 0, 0.0))
    np.testing.assert_array_equal(sample.values[:9], values[:9])
    assert np.isnan(sample.values[9:]).all() and decoder.blocks == 0x07


def test_decoder_ignores_numbers_sent_in_absent_blocks():
    _decoder, [sample] = decode(with_packet(packet_with(blocks=0x08, values=np.ones(18))))
    assert np.isnan(np.delete(sample.values, [9, 10, 11])).all() and (sample.values[9:12] == 1).all()


def test_channels_of_blocks():
    assert channels_of_blocks(0x3F) == IMU_CHANNELS
    assert channels_of_blocks(0x07) == IMU_CHANNELS[:9]
    assert channels_of_blocks(0x09) == IMU_CHANNELS[0:3] + IMU_CHANNELS[9:12]
    assert channels_of_blocks(0) == ()
    assert channels_of_blocks(0x1C7) == IMU_CHANNELS[:9]  # the torso's bits name no arm channel
    message = "blocks must be a bit mask from 0 to 0x1FF (0x1FF = all nine), got 512"
    with pytest.raises(ValueError, match=re.escape(message)):
        channels_of_blocks(0x200)
    with pytest.raises(ValueError, match="bit mask"):
        FramedEncoder(blocks=-1)


# -- bounded buffer -----------------------------------------------------------------------------


@pytest.mark.hostile("serial fault")
def test_buffer_stays_bounded_under_endless_garbage():
    decoder = FramedDecoder()
    decoder.feed(frames(1)[0], 0.0)
    rng = np.random.default_rng(5)
    fed = FRAME_BYTES
    for i in range(200):
        chunk = b"\x55" * 4096 if i < 100 else rng.integers(0, 256, 4096, dtype=np.uint8).tobytes()
        assert decoder.feed(chunk, 0.0) == []
        fed += len(chunk)
        assert decoder.pending <= MAX_ENCODED_BYTES
    c = decoder.counters
    assert accounted(decoder) == fed
    assert c["samples"] == 1 and c["resyncs"] == 1 and c["bad_frames"] >= 1 and c["truncated"] > 100


# -- registry -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", PROTOCOLS)
def test_every_protocol_round_trips_byte_by_byte(name):
    values = np.random.default_rng(2).uniform(-20, 20, (4, 18)).astype(np.float32)
    encoder = make_encoder(name)
    data = b"".join(encoder.encode(v, i, i / 60) for i, v in enumerate(values))
    decoder = make_decoder(name)
    samples = feed_all(decoder, data, list(range(len(data))))
    np.testing.assert_allclose(np.array([s.values for s in samples]), values, rtol=1e-6)
    assert decoder.counters["samples"] == 4 and decoder.counters["bytes_skipped"] == 0


def test_legacy_options_reach_the_codec():
    si = LegacyUnits(gyro="rad/s", accel="m/s^2", mag="uT")
    data = make_encoder("legacy", units=si).encode(np.ones(18), 0, 0.0)
    assert np.frombuffer(data, "<f4").reshape(6, 4)[:, 1:].tolist() == [[1.0] * 3] * 6
    [sample] = make_decoder("legacy", units=si).feed(data, 0.0)
    assert (sample.values == 1.0).all()


@pytest.mark.parametrize("make", [make_decoder, make_encoder])
def test_unknown_protocol_message(make):
    with pytest.raises(ValueError, match=re.escape("unknown protocol 'nmea' (expected one of 'legacy', 'framed')")):
        make("nmea")
