"""Shared by the benchmarks: write one section of docs/benchmarks.md, leaving the others alone."""

from __future__ import annotations

import json
import os
import platform
import re
from datetime import date
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
RESULTS = Path(__file__).resolve().parent / "results"
HEADER = "# Benchmarks\n\nEach section is written by the script it names; rerun the command to refresh it.\n"


def machine() -> str:
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def write_section(name: str, command: str, body: str, results: dict | None = None) -> None:
    """Replace section ``name`` of docs/benchmarks.md; with ``results`` (plain JSON values, the
    figures the body was computed from), also write them to benchmarks/results/NAME.json."""
    if results is not None:
        write_results(name, command, results)
    text = DOC.read_text() if DOC.exists() else HEADER
    section = (
        f"<!-- bench:{name} -->\n## {name}\n\n`{command}` ({date.today().isoformat()}, {machine()})\n\n"
        f"{body.strip()}\n<!-- /bench:{name} -->"
    )
    pattern = re.compile(rf"<!-- bench:{re.escape(name)} -->.*?<!-- /bench:{re.escape(name)} -->", re.S)
    text = pattern.sub(lambda _: section, text) if pattern.search(text) else text.rstrip() + "\n\n" + section + "\n"
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.write_text(text)


def write_results(name: str, command: str, results: dict) -> None:
    """benchmarks/results/NAME.json: the command, the date, the machine and the figures."""
    RESULTS.mkdir(exist_ok=True)
    record = {"name": name, "command": command, "date": date.today().isoformat(), "machine": machine(),
              "results": results}
    path = RESULTS / f"{name}.json"
    temporary = path.with_suffix(".json.tmp")
    temporary.write_text(json.dumps(record, indent=2, allow_nan=False) + "\n")
    temporary.replace(path)
