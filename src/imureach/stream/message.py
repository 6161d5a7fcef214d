"""The prediction message: one per sample, the same JSON object on every sink (docs/streaming.md).
How it travels (topics, encodings) is ``imureach.stream.wire``'s."""

from __future__ import annotations

import time

import numpy as np

from imureach.data.board import Board
from imureach.stream.predictor import CellDistribution, Prediction

# Version 2 adds ``target_distribution`` and ``target_sd_m`` (null from a model without a
# distribution), version 3 ``stops``; every field of an earlier version is kept with its meaning, so
# a reader of version 1 or 2 reads it.
SCHEMA = "imureach.prediction/3"
MAX_COMPONENTS = 8  # a distribution's most probable cells that travel
MIN_COMPONENT_P = 0.005  # a less probable cell is left out (its mass is 1 - the sum of "p")


def _xyz(position: np.ndarray | None) -> list[float] | None:
    return None if position is None else [round(float(v), 6) for v in position]


def to_message(prediction: Prediction, sample_rate_hz: float, stale_after_s: float, board: Board) -> dict:
    """The JSON-ready message; ``published_s`` is stamped now, on the same clock as ``received_s``.
    ``target_cell`` is the cell of ``board`` (the model's, from its checkpoint) under the target."""
    published = time.perf_counter()
    flags = set(prediction.flags)
    if published - prediction.received_s > stale_after_s:
        flags.add("stale")  # the loop fell behind the device: this estimate is already old
    target, distribution = prediction.target_m, prediction.distribution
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
        "stops": prediction.stops,
        "target_distribution": None if distribution is None else distribution_fields(distribution),
        "target_sd_m": None if distribution is None else _xyz(overall_sd_m(distribution)),
    }


def distribution_fields(distribution: CellDistribution) -> dict:
    """The most probable cells (at most MAX_COMPONENTS, each at least MIN_COMPONENT_P), most
    probable first: names, probabilities, and each one's mean and standard deviation, m."""
    order = np.argsort(-distribution.probs, kind="stable")[:MAX_COMPONENTS]
    order = [k for k in order if distribution.probs[k] >= MIN_COMPONENT_P] or list(order[:1])
    return {"cells": [distribution.cells[k] for k in order],
            "p": [round(float(distribution.probs[k]), 4) for k in order],
            "mean_m": [_xyz(distribution.means_m[k]) for k in order],
            "sd_m": [_xyz(distribution.sds_m[k]) for k in order]}


def overall_sd_m(distribution: CellDistribution) -> np.ndarray:
    """(3,) m: the whole mixture's standard deviation per axis (within and between the cells)."""
    p = distribution.probs.astype(np.float64)[:, None] / distribution.probs.sum()
    mean = (p * distribution.means_m).sum(0)
    variance = (p * (distribution.sds_m ** 2 + (distribution.means_m - mean) ** 2)).sum(0)
    return np.sqrt(variance)


STATUS_SCHEMA = "imureach.status/1"


def status_message(source: str, waiting_for: str, quiet_s: float) -> dict:
    """What the stream tells its subscribers while it has nothing to predict from (at least once
    a second): the source, what it waits for, and how long since the last prediction (s)."""
    return {"schema": STATUS_SCHEMA, "state": "waiting", "source": source, "waiting_for": waiting_for,
            "quiet_s": round(quiet_s, 3), "published_s": time.perf_counter(), "unix_time_s": time.time()}
