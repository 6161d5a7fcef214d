"""One backend and one resolution for every figure, chosen in viz/figure.py only."""

from __future__ import annotations

import ast
import struct
from pathlib import Path

import matplotlib
import pytest

import imureach
from imureach.viz.figure import DPI, plt, save_figure

PACKAGE = Path(imureach.__file__).parent
# the modules that compute what viz draws: they never import viz (viz reads their results)
COMPUTING = ("data", "sim", "features", "models", "train", "eval", "stream")


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from a PNG's header."""
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
    return found


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_save_figure_writes_a_png_at_the_one_resolution_and_closes_the_figure(tmp_path: Path) -> None:
    fig, ax = plt.subplots(figsize=(4, 2.5))
    ax.plot([0, 1], [1, 0])
    out = save_figure(fig, tmp_path / "new" / "folder" / "line.png")
    assert out == tmp_path / "new" / "folder" / "line.png"
    assert png_size(out) == (4 * DPI, round(2.5 * DPI)) == (440, 275)
    assert not plt.fignum_exists(fig.number)


def test_crop_trims_the_margins_to_what_is_drawn(tmp_path: Path) -> None:
    for crop, small in ((False, False), (True, True)):
        fig = plt.figure(figsize=(4, 4))
        fig.add_axes((0.4, 0.4, 0.2, 0.2)).plot([0, 1], [1, 0])  # a small plot amid empty margins
        width, height = png_size(save_figure(fig, tmp_path / f"{crop}.png", crop=crop))
        assert (width < 2 * DPI and height < 2 * DPI) if small else (width, height) == (4 * DPI, 4 * DPI)


def test_the_backend_is_off_screen() -> None:
    assert matplotlib.get_backend().lower() == "agg"


def test_only_viz_draws_and_only_viz_figure_picks_the_backend_or_saves() -> None:
    for path in _modules():
        name = path.relative_to(PACKAGE).as_posix()
        text = path.read_text()
        if not name.startswith("viz/"):
            assert not any(m.startswith("matplotlib") for m in _imports(path)), f"{name} imports matplotlib"
        if name != "viz/figure.py":
            assert "matplotlib.use(" not in text and ".savefig(" not in text, name
            assert "matplotlib.pyplot" not in _imports(path), name


@pytest.mark.parametrize("folder", COMPUTING)
def test_what_viz_draws_from_never_imports_viz(folder: str) -> None:
    for path in sorted((PACKAGE / folder).rglob("*.py")):
        name = path.relative_to(PACKAGE)
        assert not any(m.startswith("imureach.viz") for m in _imports(path)), f"{name} imports viz"


def test_viz_imports_no_command_line_code() -> None:
    for path in sorted((PACKAGE / "viz").glob("*.py")):
        assert not any(m.startswith(("imureach.cli", "imureach.demo")) for m in _imports(path)), path.name
