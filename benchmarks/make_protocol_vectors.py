"""Write the serial protocols' test vectors (src/imureach/stream/protocol/test_vectors.json).

Every value is exactly representable in float32, so another implementation (the firmware's
encoder, a second host decoder) can compare bytes exactly. NaN is written as JSON null.
The output is deterministic; ``--check`` fails when the stored file differs from it.

    python benchmarks/make_protocol_vectors.py [--check]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from imureach.stream.protocol.framed import ALL_BLOCKS, encode_frame
from imureach.stream.protocol.legacy import pack_raw

VECTORS_FILE = Path(__file__).resolve().parents[1] / "src" / "imureach" / "stream" / "protocol" / "test_vectors.json"
ABOUT = (
    "Serial protocol test vectors (docs/protocol.md). legacy: values are the raw numbers on the wire, "
    "in the given units, IMU_CHANNELS order. framed: values in rad/s, m/s^2, uT; null = NaN, sent as "
    "0x7FC00000; hex is the whole frame, COBS-encoded, with its 0x00 delimiter."
)
# what a three-band frame adds; the two-band vectors (and the text above) stay as they were
ABOUT_TORSO = (
    "framed vectors with a torso are three-band frames (version 2): torso holds its values in "
    "TORSO_CHANNELS order, rad/s, m/s^2, uT; blocks bits 6-8 are the torso's."
)
DEVICE_UNITS = {"gyro": "deg/s", "accel": "g", "mag": "mG"}
SI_UNITS = {"gyro": "rad/s", "accel": "m/s^2", "mag": "uT"}

# (units, raw values): wrist gyro, accel, mag, upper-arm gyro, accel, mag
LEGACY_CASES = [
    (DEVICE_UNITS, [180.0, -90.0, 0.5, 0.0, 0.0, 1.0, 1000.0, -250.0, 437.5,
                    -45.0, 0.0, 12.25, 0.03125, -1.0, 0.0, -125.0, 500.0, 0.0]),
    (SI_UNITS, [3.140625, -0.5, 0.0, 0.0, 0.0, 9.8125, 20.5, -4.25, 42.0,
                0.125, 0.25, -0.375, -9.8125, 0.0, 0.5, -30.0, 12.0, -45.5]),
    # data values equal to the markers, and a negative zero: a decoder must keep its place
    (SI_UNITS, [1000001.0, 1000002.0, 1000003.0, 2000001.0, 2000002.0, 2000003.0, -0.0, 1.0, -1.0,
                1000001.0, 0.0, 0.0, 2000003.0, 0.0, 0.0, 1000002.0, 0.0, 0.0]),
]

NAN = math.nan
# (seq, device_time_us, blocks, SI values)
FRAMED_CASES = [
    (1, 16667, ALL_BLOCKS, [0.25, -1.5, 3.140625, 0.0, 0.0, 9.8125, 20.5, -4.25, 42.0,
                            -0.125, 0.0625, 0.0, -9.8125, 0.5, 0.0, -30.0, 12.0, -45.5]),
    # zero bytes everywhere in the packet: COBS has to replace every one of them
    (0, 0, ALL_BLOCKS, [0.0] * 18),
    # wrist band only, both counters at their last value before the wrap
    (65535, 4294967295, 0x07, [0.5, 0.25, -0.75, 1.0, -2.0, 9.75, 25.0, 0.0, -40.0] + [NAN] * 9),
    # the gyroscopes only (bits 0 and 3)
    (256, 1000000, 0x09, [1.0, -1.0, 0.125] + [NAN] * 6 + [-0.5, 2.0, 0.0] + [NAN] * 6),
]

# three-band frames: (seq, device_time_us, blocks, SI values, the torso's SI values)
TORSO_CASES = [
    (2, 33334, 0x1FF, [0.25, -1.5, 3.140625, 0.0, 0.0, 9.8125, 20.5, -4.25, 42.0,
                       -0.125, 0.0625, 0.0, -9.8125, 0.5, 0.0, -30.0, 12.0, -45.5],
     [0.015625, -0.03125, 0.0, 0.5, -9.75, 0.25, 18.5, 2.0, -41.0]),
    # zero bytes everywhere: the u16 mask's high byte is 0x01
    (0, 0, 0x1FF, [0.0] * 18, [0.0] * 9),
    # the torso band dropped out of this frame (bits 6-8 clear): its values are NaN
    (300, 5000000, 0x3F, [0.5, 0.25, -0.75, 1.0, -2.0, 9.75, 25.0, 0.0, -40.0,
                          -0.5, 0.125, 1.5, 0.0, 9.8125, -0.25, 10.0, -20.0, 30.0], [NAN] * 9),
    # the wrist band and the torso's gyroscope and accelerometer, counters at their last value before the wrap
    (65535, 4294967295, 0x0C7, [1.0, -1.0, 0.125, 4.0, 0.0, -9.8125, -12.5, 3.0, 40.0] + [NAN] * 9,
     [-0.0625, 0.0, 0.25, 0.0, 0.5, 9.75] + [NAN] * 3),
]


def _json_values(values: list[float]) -> list[float | None]:
    for v in values:
        if not math.isnan(v) and float(np.float32(v)) != v:
            raise ValueError(f"{v} is not exactly representable in float32")
    return [None if math.isnan(v) else v for v in values]


def build_vectors() -> dict:
    legacy = [
        {"values": _json_values(raw), "units": units, "hex": pack_raw(np.array(raw)).hex()}
        for units, raw in LEGACY_CASES
    ]
    framed = [
        {
            "values": _json_values(values),
            "seq": seq,
            "device_time_us": time_us,
            "blocks": blocks,
            "hex": encode_frame(np.array(values), seq, time_us, blocks).hex(),
        }
        for seq, time_us, blocks, values in FRAMED_CASES
    ]
    framed += [
        {
            "values": _json_values(values),
            "torso": _json_values(torso),
            "seq": seq,
            "device_time_us": time_us,
            "blocks": blocks,
            "hex": encode_frame(np.array(values), seq, time_us, blocks, np.array(torso)).hex(),
        }
        for seq, time_us, blocks, values, torso in TORSO_CASES
    ]
    return {"about": ABOUT, "about_torso": ABOUT_TORSO, "legacy": legacy, "framed": framed}


def render(vectors: dict) -> str:
    """JSON with one vector per line, so a diff shows which vector changed."""
    parts = [f'{{\n  "about": {json.dumps(vectors["about"])}', f'  "about_torso": {json.dumps(vectors["about_torso"])}']
    for name in ("legacy", "framed"):
        rows = ",\n".join("    " + json.dumps(v, allow_nan=False) for v in vectors[name])
        parts.append(f'  "{name}": [\n{rows}\n  ]')
    return ",\n".join(parts) + "\n}\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only compare with the stored file")
    args = parser.parse_args()
    text = render(build_vectors())
    if args.check:
        same = VECTORS_FILE.exists() and VECTORS_FILE.read_text() == text
        print("up to date" if same else f"{VECTORS_FILE.name} differs: run without --check")
        return 0 if same else 1
    VECTORS_FILE.write_text(text)
    print(f"wrote {VECTORS_FILE.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
