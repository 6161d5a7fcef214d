"""The original device's marked float32 stream: exact bytes, units, resynchronisation, loss counts."""

from __future__ import annotations

import itertools
import json
import math
import re
import struct
from importlib import resources

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imureach.stream.protocol.legacy import (
    MARKER_BYTES,
    SAMPLE_BYTES,
    LegacyDecoder,
    LegacyEncoder,
    LegacyUnits,
    pack_raw,
)

SI = LegacyUnits(gyro="rad/s", accel="m/s^2", mag="uT")
M1, M2, M3, M4, M5, M6 = (struct.unpack("<f", m)[0] for m in MARKER_BYTES)


def legacy_vectors() -> list[dict]:
    text = resources.files("imureach.stream.protocol").joinpath("test_vectors.json").read_text()
    return json.loads(text)["legacy"]


def random_values(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 18) float32 values in SI units, never equal to a marker."""
    return rng.uniform(-50.0, 50.0, size=(n, 18)).astype(np.float32)


def si_stream(values: np.ndarray) -> list[bytes]:
    return [pack_raw(v) for v in values]


def feed_all(decoder: LegacyDecoder, data: bytes, splits: list[int] | None = None) -> list:
    cuts = [0, *sorted({s % (len(data) + 1) for s in splits or []}), len(data)]
    samples = []
    for start, end in itertools.pairwise(cuts):
        samples += decoder.feed(data[start:end], received_s=float(start))
    return samples


def assert_accounted(decoder: LegacyDecoder, n_bytes: int) -> None:
    """Every byte fed is in a decoded sample, skipped, or kept for the next call."""
    c = decoder.counters
    assert SAMPLE_BYTES * c["samples"] + c["bytes_skipped"] + decoder.pending == n_bytes


# -- exact bytes --------------------------------------------------------------------------------


@pytest.mark.parametrize("index", range(3))
def test_vector_bytes_and_decoded_values(index):
    vector = legacy_vectors()[index]
    raw = np.array(vector["values"], dtype=np.float64)
    units = LegacyUnits(**vector["units"])
    assert LegacyEncoder(SI).encode(raw).hex() == vector["hex"]
    [sample] = LegacyDecoder(units).feed(bytes.fromhex(vector["hex"]), received_s=2.5)
    expected = (raw * units.to_si()).astype(np.float32)
    assert sample.values.dtype == np.float32
    np.testing.assert_array_equal(sample.values, expected)
    assert (sample.received_s, sample.seq, sample.device_time_s, sample.lost_before) == (2.5, None, None, 0)


def test_sample_layout_is_marker_then_xyz_little_endian():
    data = pack_raw(np.arange(1, 19, dtype=np.float64))
    words = struct.unpack("<24f", data)
    assert len(data) == 96
    assert words[0::4] == (M1, M2, M3, M4, M5, M6)
    assert words[1:4] == (1.0, 2.0, 3.0) and words[21:24] == (16.0, 17.0, 18.0)
    assert data[:4] == bytes.fromhex("10247449")  # 1000001.0


# -- units --------------------------------------------------------------------------------------


def test_default_units_convert_to_si():
    raw = np.zeros(18)
    raw[[0, 9]] = 180.0  # deg/s
    raw[[3, 12]] = 1.0  # g
    raw[[6, 15]] = 1000.0  # mG
    [sample] = LegacyDecoder().feed(pack_raw(raw), 0.0)
    assert sample.values[0] == sample.values[9] == np.float32(math.pi)
    assert sample.values[3] == sample.values[12] == np.float32(9.80665)
    assert sample.values[6] == sample.values[15] == np.float32(100.0)


def test_gauss_and_si_units():
    raw = np.zeros(18)
    raw[6] = 0.5
    [sample] = LegacyDecoder(LegacyUnits(mag="gauss")).feed(pack_raw(raw), 0.0)
    assert sample.values[6] == np.float32(50.0)


def test_encoder_converts_si_to_device_units():
    si = np.zeros(18)
    si[0], si[3], si[6] = math.pi, 9.80665, 100.0
    words = struct.unpack("<24f", LegacyEncoder().encode(si, seq=7, device_time_s=1.0))
    assert (words[1], words[5], words[9]) == (180.0, 1.0, 1000.0)


def test_nan_passes_through():
    raw = np.full(18, np.nan)
    raw[3] = 1.0  # g
    [sample] = LegacyDecoder().feed(pack_raw(raw), 0.0)
    words = np.frombuffer(LegacyEncoder().encode(np.full(18, np.nan)), "<f4").reshape(6, 4)
    assert np.isnan(words[:, 1:]).all()
    assert np.isnan(np.delete(sample.values, 3)).all() and sample.values[3] == np.float32(9.80665)


@pytest.mark.parametrize(
    "units, message",
    [
        ({"gyro": "rpm"}, "LegacyUnits.gyro: unknown unit 'rpm' (expected one of 'deg/s', 'rad/s')"),
        ({"accel": "mg"}, "LegacyUnits.accel: unknown unit 'mg' (expected one of 'g', 'm/s^2')"),
        ({"mag": "nT"}, "LegacyUnits.mag: unknown unit 'nT' (expected one of 'mG', 'uT', 'gauss')"),
    ],
)
def test_unknown_unit_message(units, message):
    with pytest.raises(ValueError, match=f"^{re.escape(message)}$"):
        LegacyUnits(**units)


def test_encoder_refuses_wrong_shape():
    with pytest.raises(ValueError, match=r"shape \(18,\)"):
        LegacyEncoder().encode(np.zeros(6))


# -- round trip ---------------------------------------------------------------------------------

float32s = st.floats(min_value=-1e6, max_value=1e6, width=32)


@settings(max_examples=60, deadline=None)
@given(
    values=st.lists(st.lists(float32s, min_size=18, max_size=18), min_size=1, max_size=6),
    splits=st.lists(st.integers(min_value=0, max_value=600), max_size=12),
)
def test_round_trip_in_si_units_is_exact_at_any_split(values, splits):
    values = np.array(values, dtype=np.float32)
    data = b"".join(LegacyEncoder(SI).encode(v) for v in values)
    decoder = LegacyDecoder(SI)
    samples = feed_all(decoder, data, splits)
    np.testing.assert_array_equal(np.array([s.values for s in samples]), values)
    assert decoder.counters["samples"] == len(values) and decoder.counters["bytes_skipped"] == 0
    assert decoder.pending == 0


@settings(max_examples=30, deadline=None)
@given(values=st.lists(float32s, min_size=18, max_size=18))
def test_round_trip_in_device_units_is_within_float32_rounding(values):
    values = np.array(values, dtype=np.float32)
    [sample] = LegacyDecoder().feed(LegacyEncoder().encode(values), 0.0)
    np.testing.assert_allclose(sample.values, values, rtol=3e-7, atol=1e-30)


# -- resynchronisation --------------------------------------------------------------------------


def decode_damaged(damage, n: int = 5, seed: int = 0, byte_by_byte: bool = False):
    """Decode ``n`` samples after ``damage(list of sample bytes) -> bytes``; also the originals."""
    values = random_values(np.random.default_rng(seed), n)
    data = damage(si_stream(values))
    decoder = LegacyDecoder(SI)
    samples = feed_all(decoder, data, list(range(len(data))) if byte_by_byte else None)
    assert_accounted(decoder, len(data))
    return decoder, samples, values


def check_kept(samples, values, kept: list[int], lost_before: list[int]) -> None:
    np.testing.assert_array_equal(np.array([s.values for s in samples]), values[kept])
    assert [s.lost_before for s in samples] == lost_before


@pytest.mark.hostile("serial fault")
@pytest.mark.parametrize("byte_by_byte", [False, True])
def test_inserted_byte_inside_a_sample(byte_by_byte):
    decoder, samples, values = decode_damaged(
        lambda s: b"".join(s[:2]) + s[2][:40] + b"\x99" + s[2][40:] + b"".join(s[3:]), byte_by_byte=byte_by_byte
    )
    check_kept(samples, values, [0, 1, 3, 4], [0, 0, 2, 0])  # 97 bytes skipped: ceil(97 / 96) = 2
    assert dict(decoder.counters) == {"samples": 4, "bytes_skipped": 97, "resyncs": 1, "lost": 2}


@pytest.mark.hostile("serial fault")
def test_deleted_byte_inside_a_sample():
    decoder, samples, values = decode_damaged(lambda s: b"".join(s[:2]) + s[2][:40] + s[2][41:] + b"".join(s[3:]))
    check_kept(samples, values, [0, 1, 3, 4], [0, 0, 1, 0])
    assert dict(decoder.counters) == {"samples": 4, "bytes_skipped": 95, "resyncs": 1, "lost": 1}


@pytest.mark.hostile("serial fault")
def test_corrupted_marker():
    def corrupt(s):
        bad = bytearray(s[1])
        bad[33] ^= 0x04  # inside the wrist magnetometer marker
        return s[0] + bytes(bad) + b"".join(s[2:])

    decoder, samples, values = decode_damaged(corrupt)
    check_kept(samples, values, [0, 2, 3, 4], [0, 1, 0, 0])
    assert dict(decoder.counters) == {"samples": 4, "bytes_skipped": 96, "resyncs": 1, "lost": 1}


@pytest.mark.hostile("serial fault")
def test_garbage_at_start_is_skipped_but_not_lost():
    garbage = bytes(range(7, 44)) + MARKER_BYTES[0] + b"\x01\x02"  # includes a false first marker
    decoder, samples, values = decode_damaged(lambda s: garbage + b"".join(s), n=3)
    check_kept(samples, values, [0, 1, 2], [0, 0, 0])
    assert dict(decoder.counters) == {"samples": 3, "bytes_skipped": len(garbage), "resyncs": 0, "lost": 0}


@pytest.mark.hostile("serial fault")
def test_joining_mid_sample():
    decoder, samples, values = decode_damaged(lambda s: b"".join(s)[50:], n=4, byte_by_byte=True)
    check_kept(samples, values, [1, 2, 3], [0, 0, 0])
    assert decoder.counters["bytes_skipped"] == 46 and decoder.counters["lost"] == 0


@pytest.mark.hostile("serial fault")
def test_data_equal_to_markers_in_sync():
    values = np.array([[M1, M2, M3, M4, M5, M6, M1, M1, M1, M2, M3, M4, M5, M6, M1, M6, M5, M4]] * 3, np.float32)
    decoder = LegacyDecoder(SI)
    samples = feed_all(decoder, b"".join(si_stream(values)), list(range(0, 300, 5)))
    np.testing.assert_array_equal(np.array([s.values for s in samples]), values)
    assert decoder.counters["bytes_skipped"] == 0


@pytest.mark.hostile("serial fault")
@pytest.mark.parametrize("byte_by_byte", [False, True])
def test_decoy_markers_in_data_do_not_fool_resync(byte_by_byte):
    """Sample 1 loses its first marker; its x values read as markers 1..5 from offset 4."""

    def decoy(s):
        values = random_values(np.random.default_rng(1), 1)[0]
        values[[0, 3, 6, 9, 12]] = [M1, M2, M3, M4, M5]
        bad = bytearray(pack_raw(values))
        bad[0] ^= 0x01
        return s[0] + bytes(bad) + b"".join(s[2:])

    decoder, samples, values = decode_damaged(decoy, byte_by_byte=byte_by_byte)
    check_kept(samples, values, [0, 2, 3, 4], [0, 1, 0, 0])
    assert dict(decoder.counters) == {"samples": 4, "bytes_skipped": 96, "resyncs": 1, "lost": 1}


@pytest.mark.hostile("serial fault")
def test_lost_counts_add_up_over_several_episodes():
    def damage(s):
        return s[0] + s[1][:10] + s[2] + b"\xff" * 200 + s[3] + s[4][5:] + s[5]  # 86, 200, 91 bytes lost

    decoder, samples, _ = decode_damaged(damage, n=6)
    assert [s.lost_before for s in samples] == [0, 1, 3, 1]
    assert dict(decoder.counters) == {"samples": 4, "bytes_skipped": 10 + 200 + 91, "resyncs": 3, "lost": 5}


@pytest.mark.hostile("serial fault")
def test_buffer_stays_bounded_under_endless_garbage():
    rng = np.random.default_rng(3)
    decoder = LegacyDecoder()
    fed = 0
    for _ in range(200):
        chunk = bytearray(rng.integers(0, 256, 4096, dtype=np.uint8).tobytes())
        for at in rng.integers(0, 4090, 40):  # many false first markers, some with a true second
            chunk[at : at + 4] = MARKER_BYTES[0]
            if at + 20 <= len(chunk):
                chunk[at + 16 : at + 20] = MARKER_BYTES[1]
        assert decoder.feed(bytes(chunk), 0.0) == []
        fed += len(chunk)
        assert decoder.pending < SAMPLE_BYTES
    assert_accounted(decoder, fed)
    assert decoder.counters["resyncs"] == 0 and decoder.counters["samples"] == 0
