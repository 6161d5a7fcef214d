"""Named recording campaigns: how many reaches, in how many donning sessions, by name.

``full`` is the paper's protocol (the simulator's defaults: 840 training / 336 test reaches);
``quick`` and ``tiny`` are smaller campaigns of the same physics, for minutes-long studies and
smoke runs. The reproduction's study profiles and tuning's default dataset take theirs from here.
"""

from __future__ import annotations

import dataclasses

from imureach.errors import InputError
from imureach.sim.config import ProtocolConfig, SimulatorConfig

CAMPAIGNS: dict[str, ProtocolConfig] = {
    "tiny": ProtocolConfig(train_per_cell=2, test_per_cell=1, train_sessions=2, test_sessions=1),  # 84 / 42
    "quick": ProtocolConfig(train_per_cell=6, test_per_cell=2, train_sessions=3, test_sessions=1),  # 252 / 84
    "full": ProtocolConfig(),  # 840 / 336
}


def campaign(name: str, seed: int = 0) -> SimulatorConfig:
    """The simulator config of campaign ``name``, default physics, simulator seed ``seed``."""
    if name not in CAMPAIGNS:
        raise InputError(f"unknown campaign {name!r}; choose from {', '.join(CAMPAIGNS)}")
    return dataclasses.replace(SimulatorConfig(seed=seed), protocol=CAMPAIGNS[name])
