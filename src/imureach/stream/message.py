"""The prediction message: one per sample, the same JSON object on every sink (docs/streaming.md).
How it travels (topics, encodings) is ``imureach.stream.wire``'s."""

from __future__ import annotations

import time

import numpy as np

from imureach.data.board import Board
from imureach.stream.predictor import Prediction

SCHEMA = "imureach.prediction/1"


def _xyz(position: np.ndarray | None) -> list[float] | None:
    return None if position is None else [round(float(v), 6) for v in position]


def to_message(prediction: Prediction, sample_rate_hz: float, stale_after_s: float, board: Board) -> dict:
    """The JSON-ready message; ``published_s`` is stamped now, on the same clock as ``received_s``.
    ``target_cell`` is the cell of ``board`` (the model's, from its checkpoint) under the target."""
    published = time.perf_counter()
    flags = set(prediction.flags)
    if published - prediction.received_s > stale_after_s:
        flags.add("stale")  # the loop fell behind the device: this estimate is already old
    target = prediction.target_m
    return {
        "schema": SCHEMA,
        "seq": prediction.seq,
        "device_time_s": prediction.device_time_s,
        "received_s": prediction.received_s,
        "published_s": published,
        "unix_time_s": time.time(),
        "wrist_m": _xyz(prediction.wrist_m),
        "target_m": _xyz(target),
        "target_cell": None if target is None else (board.cell_at(target[0], target[2]) or None),
        "reach": prediction.reach,
        "reach_s": max(prediction.reach_samples - 1, 0) / sample_rate_hz,
        "compute_ms": round(prediction.compute_s * 1000.0, 4),
        "flags": sorted(flags),
    }


STATUS_SCHEMA = "imureach.status/1"


def status_message(source: str, waiting_for: str, quiet_s: float) -> dict:
    """What the stream tells its subscribers while it has nothing to predict from (at least once
    a second): the source, what it waits for, and how long since the last prediction (s)."""
    return {"schema": STATUS_SCHEMA, "state": "waiting", "source": source, "waiting_for": waiting_for,
            "quiet_s": round(quiet_s, 3), "published_s": time.perf_counter(), "unix_time_s": time.time()}
