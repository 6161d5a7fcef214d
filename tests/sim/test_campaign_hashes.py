"""Two-band campaigns stay value for value what they were: the digests below are of every column's
values, in order, of campaigns drawn before the optional torso band existed (then recorded as the
SHA-256 of episodes.parquet; the file's bytes also hold the Parquet writer's version, so the
values are hashed instead, with the writer left out), and must never change by accident."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from imureach.data.dataset import read_dataset, write_dataset
from imureach.sim.campaigns import campaign
from imureach.sim.config import ProtocolConfig, SimulatorConfig, StanceConfig
from imureach.sim.reaches import study_campaign
from imureach.sim.simulator import simulate_dataset

SHORT = ProtocolConfig(train_per_cell=1, test_per_cell=0, train_sessions=1, test_sessions=1, episode_length=30)

RECORDED = {
    "tiny": (campaign("tiny"), "sha256:0c457e7d7d8839517327728caf141d08fb468972318001f3e8d9c09ca172b316"),
    "short": (SimulatorConfig(seed=3, protocol=SHORT),
              "sha256:01188ec764b943e0c8aeed1ca52196a4ca5599e2886afce1377067181565fa5e"),
    "short, stance blocks, other band": (
        dataclasses.replace(SimulatorConfig(seed=5, protocol=SHORT), stance=StanceConfig(block_reaches=(2, 4)),
                            device_seed=1),
        "sha256:632d1bc043e5704caa34dd54f9fe1916343e6a4b899f5f9897e817f28b2c8e0c"),
    "hand-over session of p2": (study_campaign("p2", 42, 4, "handover"),
                                "sha256:e05565eabe8c70b93ea0d3084d49053754d3a266c538ec1ca9c226b9d5af570e"),
}


def values_digest(table: pa.Table) -> str:
    """SHA-256 of each column's name, type and values, in the table's order."""
    digest = hashlib.sha256()
    for name in table.column_names:
        column = table.column(name).combine_chunks()
        digest.update(name.encode() + b"\0" + str(column.type).encode() + b"\0")
        if pa.types.is_string(column.type) or pa.types.is_large_string(column.type):
            digest.update("\0".join(column.to_pylist()).encode())
        else:
            digest.update(np.ascontiguousarray(column.to_numpy(zero_copy_only=False)).tobytes())
    return "sha256:" + digest.hexdigest()


@pytest.mark.parametrize("name", list(RECORDED))
def test_two_band_campaign_is_value_for_value_unchanged(name: str, tmp_path: Path) -> None:
    config, recorded = RECORDED[name]
    write_dataset(simulate_dataset(config), tmp_path / "ds")
    assert values_digest(read_dataset(tmp_path / "ds").table) == recorded
    written = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert written["schema_version"] == 1
    assert len(written["channels"]) == 18
