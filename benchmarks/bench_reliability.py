"""Reliability: the suite's hostile-input tests by kind, run with a hang guard, and the fuzz run.

Runs every test marked ``hostile`` (damaged datasets, tampered checkpoints, malformed robot
messages, serial faults, kills mid-write, ...) and counts, per kind of bad input, the cases tried,
those handled (a clear error or a counted skip, and nothing lost), crashes, hangs and cases where
recorded data was lost. Adds the longer fuzz run's counts from benchmarks/results/reliability-fuzz.json
(``python benchmarks/bench_fuzz.py``) when present.

    python benchmarks/bench_reliability.py
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _report import RESULTS, write_section

HERE = Path(__file__).resolve().parent
COMMAND = "python benchmarks/bench_reliability.py"
COLUMNS = ("cases", "handled", "crashes", "hangs", "data_lost")


def run_hostile_tests() -> tuple[dict[str, dict[str, int]], int]:
    with tempfile.TemporaryDirectory() as scratch:
        out = Path(scratch) / "reliability.json"
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(HERE), os.environ.get("PYTHONPATH")])),
               "IMUREACH_RELIABILITY_OUT": str(out)}
        # one process (-n 0): the plugin counts the outcomes where the tests run
        pytest = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "0"]
        run = subprocess.run([*pytest, "-p", "reliability_plugin", "-m", "hostile"], cwd=HERE.parent, env=env)
        return json.loads(out.read_text()), run.returncode


def table(tally: dict[str, dict[str, int]]) -> tuple[list[str], dict[str, int]]:
    totals = {column: sum(counts.get(column, 0) for counts in tally.values()) for column in COLUMNS}
    lines = ["| bad input | " + " | ".join(COLUMNS).replace("_", " ") + " |", "|---" * (len(COLUMNS) + 1) + "|"]
    for kind, counts in tally.items():
        lines.append(f"| {kind} | " + " | ".join(str(counts.get(c, 0)) for c in COLUMNS) + " |")
    lines.append("| **all** | " + " | ".join(f"**{totals[c]}**" for c in COLUMNS) + " |")
    return lines, totals


def fuzz_lines() -> tuple[list[str], dict | None]:
    path = RESULTS / "reliability-fuzz.json"
    if not path.exists():
        return ["The longer fuzz run has not been run here (`python benchmarks/bench_fuzz.py`)."], None
    fuzz = json.loads(path.read_text())
    return [f"The longer fuzz run (`{fuzz['command']}`, {fuzz['date']}): its section `reliability-fuzz` below, "
            f"figures in benchmarks/results/reliability-fuzz.json."], fuzz["results"]


def verdict(totals: dict[str, int], returncode: int) -> str:
    failures = totals["crashes"] + totals["hangs"] + totals["data_lost"]
    if failures == 0 and returncode == 0:
        return (f"All {totals['cases']} cases were handled: {totals['crashes']} crashes, {totals['hangs']} hangs, "
                f"{totals['data_lost']} cases of data lost.")
    return (f"Not every case held: {totals['crashes']} crashes, {totals['hangs']} hangs, {totals['data_lost']} cases "
            f"of data lost, of {totals['cases']} (pytest exit code {returncode}).")


def main() -> None:
    tally, returncode = run_hostile_tests()
    lines, totals = table(tally)
    fuzz, fuzz_results = fuzz_lines()
    body = "\n".join(["The suite's hostile-input tests (`-m hostile`), one row per kind of bad input; a case is one "
                      "test or one parameter of a parametrised test; a hang is a case past 120 s.", "", *lines, "",
                      verdict(totals, returncode), "", *fuzz])
    write_section("reliability", COMMAND, body, {"suite": tally, "totals": totals, "pytest_returncode": returncode,
                                                  "fuzz": fuzz_results})
    print(body)


if __name__ == "__main__":
    main()
