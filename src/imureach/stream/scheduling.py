"""Operating-system knobs for a low-latency loop (Linux): a core of its own.

A real-time priority (SCHED_FIFO) was measured and left out: with spinning reads it starves
the kernel work that delivers the serial bytes, and the tail latency grows threefold.
"""

from __future__ import annotations

import os

from imureach.errors import InputError


def pin(cpu: int | None = None) -> None:
    """Run this process on ``cpu`` only (None: leave the affinity alone)."""
    if cpu is None:
        return
    allowed = sorted(os.sched_getaffinity(0))
    if cpu not in allowed:
        raise InputError(f"--cpu {cpu}: this process may run on CPUs {allowed} only")
    os.sched_setaffinity(0, {cpu})
