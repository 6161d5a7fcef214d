"""Shared fixtures: small simulated campaigns (the simulator is the test oracle)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from imureach.data.dataset import Dataset, write_dataset
from imureach.sim.config import ImuConfig, ProtocolConfig, SimulatorConfig
from imureach.sim.simulator import Simulation, run_simulation, to_dataset

# tiny trained models (session fixtures), shared by the training, checkpoint, eval and streaming tests
pytest_plugins = ["tests.trained_models"]

SMALL_PROTOCOL = ProtocolConfig(train_per_cell=2, test_per_cell=1, train_sessions=2, test_sessions=1)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The long end-to-end runs (``slow``) first: with the suite on several workers (pytest-xdist,
    work stealing), one worker starts on them while the others take the short tests, and none of
    them is left to run alone at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)  # stable: the rest keep their order


def small_config(seed: int = 7, **changes) -> SimulatorConfig:
    """84 train + 42 test episodes: every cell, a few sessions, default physics."""
    return dataclasses.replace(SimulatorConfig(seed=seed, protocol=SMALL_PROTOCOL), **changes)


@pytest.fixture(scope="session")
def small_sim() -> Simulation:
    return run_simulation(small_config())


@pytest.fixture(scope="session")
def ideal_sim() -> Simulation:
    """Same campaign with ideal sensors: no noise, offsets, iron or quantisation."""
    return run_simulation(small_config(imu=ImuConfig(enabled=False)))


@pytest.fixture(scope="session")
def small_dataset(small_sim: Simulation) -> Dataset:
    return to_dataset(small_sim)


@pytest.fixture(scope="session")
def small_dataset_dir(small_dataset: Dataset, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("datasets") / "small"
    write_dataset(small_dataset, path)
    return path
