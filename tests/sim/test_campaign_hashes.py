"""Two-band campaigns stay byte for byte what they were: the content hashes of episodes.parquet
below were recorded before the optional torso band existed, and must never change by accident."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from imureach.data.dataset import write_dataset
from imureach.sim.campaigns import campaign
from imureach.sim.config import ProtocolConfig, SimulatorConfig, StanceConfig
from imureach.sim.reaches import study_campaign
from imureach.sim.simulator import simulate_dataset

SHORT = ProtocolConfig(train_per_cell=1, test_per_cell=0, train_sessions=1, test_sessions=1, episode_length=30)

RECORDED = {
    "tiny": (campaign("tiny"), "sha256:91bd13f2b980219ef0e81582eff3c2d4d3c39f82ff0798313fa2f06640d83830"),
    "short": (SimulatorConfig(seed=3, protocol=SHORT),
              "sha256:0ce6a5135872f0128384e81403f4b558350c6e1b8663d5b87737578230ef6539"),
    "short, stance blocks, other band": (
        dataclasses.replace(SimulatorConfig(seed=5, protocol=SHORT), stance=StanceConfig(block_reaches=(2, 4)),
                            device_seed=1),
        "sha256:ef6e48e75d8fb6688eba778620b823b47fa9bf57ea4414f6a05afed3345121cf"),
    "hand-over session of p2": (study_campaign("p2", 42, 4, "handover"),
                                "sha256:4c36f87110562629c58d6071f02a7bfdfea59ab55e279184db25c3e2b8437f92"),
}


@pytest.mark.parametrize("name", list(RECORDED))
def test_two_band_campaign_is_byte_for_byte_unchanged(name: str, tmp_path: Path) -> None:
    config, recorded = RECORDED[name]
    meta = write_dataset(simulate_dataset(config), tmp_path / "ds")
    assert meta.content_hash == recorded
    written = json.loads((tmp_path / "ds" / "dataset.json").read_text())
    assert written["schema_version"] == 1
    assert len(written["channels"]) == 18
