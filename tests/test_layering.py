"""Data flows one way: each part imports only what lies upstream of it (STYLE.md, the shape of the system).

Every import statement of every module is read from its source (function-level ones too, so a lazy
import cannot hide a dependency) and held against the rules below.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import imureach

PACKAGE = Path(imureach.__file__).parent
TRAINING_SIDE = ("imureach.train", "imureach.study", "imureach.tune", "imureach.record", "imureach.demo")
LIVE_ROBOT = ("imureach.robot.live", "imureach.robot.commit", "imureach.robot.planner", "imureach.robot.panda",
              "imureach.robot.workspace", "imureach.robot.franka")

# (modules the rule is about, imports they must not make, why)
RULES = [
    (("imureach.stream",), TRAINING_SIDE + ("imureach.sim",),
     "the real-time host path runs on checkpoints and a device"),
    (("imureach.models",), TRAINING_SIDE, "deployment loads models without training code"),
    (("imureach.robot",), TRAINING_SIDE, "the robot side runs on checkpoints only"),
    (LIVE_ROBOT, ("imureach.sim",), "the live robot acts on the prediction stream, not on a simulation"),
    (("imureach.sim", "imureach.data"), ("imureach.models", "imureach.train", "torch"),
     "data sources and the dataset know nothing of models"),
    (("imureach",), ("imureach.cli",), "no library module depends on the command line"),
    (("imureach.tune",), ("imureach.study", "imureach.demo"),
     "tuning shares the named campaigns and profiles, not the study"),
    (("imureach.calibration",), TRAINING_SIDE + ("imureach.sim", "imureach.robot"),
     "a person's correction is fitted and applied on checkpoints and samples"),
    (("imureach.ros.writer", "imureach.ros.messages"), TRAINING_SIDE + ("imureach.sim",),
     "the ROS 2 writer runs on the real-time path"),
]


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Absolute names of every module that ``path`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


MODULES = {module_name(path): imports_of(path) for path in sorted(PACKAGE.rglob("*.py"))}


def within(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == prefix or name.startswith(prefix + ".") for prefix in prefixes)


@pytest.mark.parametrize("subjects, forbidden, why", RULES, ids=[rule[2] for rule in RULES])
def test_imports_flow_one_way(subjects, forbidden, why) -> None:
    offences = sorted(
        f"{module} imports {name}"
        for module, names in MODULES.items()
        if within(module, subjects) and not within(module, ("imureach.cli",))
        for name in names
        if within(name, forbidden)
    )
    assert not offences, f"{why}:\n" + "\n".join(offences)


def test_the_rules_see_the_imports() -> None:
    """The reader finds what it must (a reader that finds nothing would pass every rule)."""
    assert "imureach.stream.predictor" in MODULES["imureach.stream.pipeline"] or any(
        within(name, ("imureach.stream",)) for name in MODULES["imureach.stream.pipeline"])
    assert "imureach.cli.data" in MODULES["imureach.cli"] or "imureach.cli" in MODULES["imureach.cli"]
    assert within("imureach.cli.data", ("imureach.cli",)) and not within("imureach.client", ("imureach.cli",))
