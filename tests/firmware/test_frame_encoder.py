"""The firmware's C frame encoder, built for the host: byte for byte what the protocol says."""

from __future__ import annotations

import json
import shutil
import subprocess
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from imureach.stream.protocol.framed import FramedDecoder, encode_frame
from imureach.stream.protocol.legacy import pack_raw

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware"
COMPILER = shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(COMPILER is None, reason="no C compiler on this machine")


@pytest.fixture(scope="module")
def encoder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    binary = tmp_path_factory.mktemp("firmware") / "encode_vectors"
    sources = [FIRMWARE / "imureach_band" / "frame_encoder.c", FIRMWARE / "host" / "encode_vectors.c"]
    subprocess.run([COMPILER, "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-o", str(binary),
                    *map(str, sources)], check=True)
    return binary


def bits(values) -> str:
    floats = np.array([np.nan if v is None else v for v in values], dtype="<f4")
    floats[np.isnan(floats)] = np.frombuffer(bytes.fromhex("0000c07f"), dtype="<f4")[0]
    return " ".join(f"{b:08x}" for b in floats.view("<u4"))


def run(encoder: Path, lines: list[str]) -> list[str]:
    result = subprocess.run([str(encoder)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True)
    return result.stdout.split()


def framed_line(vector: dict) -> str:
    """A two-band frame's line, or a three-band one's (the torso's values after the arm bands')."""
    kind, values = ("torso", vector["values"] + vector["torso"]) if "torso" in vector else ("framed", vector["values"])
    return f"{kind} {vector['seq']} {vector['device_time_us']} {vector['blocks']} {bits(values)}"


def test_matches_the_protocol_test_vectors(encoder: Path) -> None:
    vectors = json.loads(resources.files("imureach.stream.protocol").joinpath("test_vectors.json").read_text())
    assert any("torso" in v for v in vectors["framed"]) and any("torso" not in v for v in vectors["framed"])
    lines = [framed_line(v) for v in vectors["framed"]]
    lines += [f"legacy {bits(v['values'])}" for v in vectors["legacy"]]
    expected = [v["hex"] for v in vectors["framed"]] + [v["hex"] for v in vectors["legacy"]]
    assert run(encoder, lines) == expected


def test_random_samples_equal_the_python_encoder_and_decode(encoder: Path) -> None:
    rng = np.random.default_rng(3)
    values = (rng.standard_normal((50, 18)) * rng.choice([0.0, 1e-3, 1.0, 100.0], (50, 18))).astype(np.float32)
    seqs, times, masks = rng.integers(0, 65536, 50), rng.integers(0, 2**32, 50), rng.integers(0, 64, 50)
    lines = [f"framed {s} {t} {m} {bits(v)}" for v, s, t, m in zip(values, seqs, times, masks)]
    lines += [f"legacy {bits(v)}" for v in values]
    out = run(encoder, lines)
    framed = [bytes.fromhex(h) for h in out[:50]]
    assert framed == [encode_frame(v, int(s), int(t), int(m)) for v, s, t, m in zip(values, seqs, times, masks)]
    assert [bytes.fromhex(h) for h in out[50:]] == [pack_raw(v) for v in values]
    decoder = FramedDecoder()
    samples = decoder.feed(b"\x00" + b"".join(framed), 0.0)
    assert len(samples) == 50 and decoder.counters["crc_errors"] == 0


def test_random_three_band_samples_equal_the_python_encoder_and_decode(encoder: Path) -> None:
    rng = np.random.default_rng(4)
    values = (rng.standard_normal((50, 27)) * rng.choice([0.0, 1e-3, 1.0, 100.0], (50, 27))).astype(np.float32)
    seqs, times, masks = rng.integers(0, 65536, 50), rng.integers(0, 2**32, 50), rng.integers(0, 512, 50)
    out = run(encoder, [f"torso {s} {t} {m} {bits(v)}" for v, s, t, m in zip(values, seqs, times, masks)])
    framed = [bytes.fromhex(h) for h in out]
    assert framed == [encode_frame(v[:18], int(s), int(t), int(m), torso=v[18:])
                      for v, s, t, m in zip(values, seqs, times, masks)]
    decoder = FramedDecoder()
    samples = decoder.feed(b"\x00" + b"".join(framed), 0.0)
    assert len(samples) == 50 and decoder.counters["torso_samples"] == 50 and decoder.counters["crc_errors"] == 0
    present = np.array([[bool(m >> (i // 3) & 1) for i in range(27)] for m in masks])
    got = np.array([np.concatenate([s.values, s.torso]) for s in samples])
    np.testing.assert_array_equal(got, np.where(present, values, np.nan))
