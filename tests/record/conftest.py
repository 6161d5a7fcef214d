"""The recorded session most recording tests start from: ``CELLS`` reached in order by the
simulated band, recorded by the guided session, with the take its motion capture exported."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.record.sessions import CELLS, record, simulate_session


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    return simulate_session(CELLS, tmp_path_factory.mktemp("take"))


@pytest.fixture(scope="module")
def recorded(session, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("recordings") / "rec"
    summary = record(folder, iter(session.samples))
    assert (summary.recorded, summary.remaining, summary.interrupted) == (6, 0, False)
    return folder
