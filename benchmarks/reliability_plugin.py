"""A pytest plugin for bench_reliability.py: counts the hostile-input tests by kind and outcome.

A test takes part with ``@pytest.mark.hostile("kind")`` (``data=True`` where it asserts that no
recorded data is lost). Each collected case counts once, so a parametrised or hypothesis-driven
test counts its parameters; a test that runs past ``HANG_S`` is stopped and counted as a hang.
"""

from __future__ import annotations

import json
import os
import signal
from collections import defaultdict

import pytest

HANG_S = int(os.environ.get("IMUREACH_RELIABILITY_HANG_S", "120"))
OUT = os.environ.get("IMUREACH_RELIABILITY_OUT", "reliability.json")


class Hang(Exception):
    """The test ran past HANG_S seconds."""


_kinds: dict[str, tuple[str, bool]] = {}
_tally: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))


def pytest_collection_modifyitems(items) -> None:
    for item in items:
        marker = item.get_closest_marker("hostile")
        if marker is not None:
            _kinds[item.nodeid] = (marker.args[0], bool(marker.kwargs.get("data", False)))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    def _stop(signum, frame):
        raise Hang(f"ran past {HANG_S} s")

    previous = signal.signal(signal.SIGALRM, _stop)
    signal.alarm(HANG_S)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def pytest_runtest_logreport(report) -> None:
    if report.nodeid not in _kinds or (report.when != "call" and report.passed):
        return
    kind, guards_data = _kinds[report.nodeid]
    tally = _tally[kind]
    if report.when == "call" and report.passed:
        tally["cases"] += 1
        tally["handled"] += 1
    elif report.failed:
        tally["cases"] += 1
        hang = "Hang: ran past" in str(report.longrepr)
        tally["hangs" if hang else "crashes"] += 1
        tally["data_lost"] += int(guards_data and not hang)
    elif report.skipped:
        tally["skipped"] += 1


def pytest_sessionfinish(session) -> None:
    with open(OUT, "w") as file:
        json.dump({kind: dict(counts) for kind, counts in sorted(_tally.items())}, file, indent=2)
