"""The command line as a user meets it: tiny end-to-end runs and the errors it prints."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from imureach.cli import main
from imureach.config import from_dict
from imureach.data.dataset import read_dataset
from imureach.sim.config import SimulatorConfig

TINY = ["--train-per-cell", "1", "--test-per-cell", "1", "--train-sessions", "2", "--test-sessions", "1"]


def assert_real_png(path: Path, min_size: int = 300) -> None:
    image = matplotlib.image.imread(path)
    assert image.shape[0] >= min_size and image.shape[1] >= min_size
    assert image[..., :3].std() > 0.05  # something is drawn, not a blank canvas


@pytest.fixture(scope="module")
def tiny_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "tiny"
    assert main(["simulate", "--out", str(out), "--seed", "5", *TINY]) == 0
    return out


def test_simulate_writes_a_dataset_that_info_describes(tiny_dir: Path, capsys: pytest.CaptureFixture) -> None:
    dataset = read_dataset(tiny_dir)
    assert dataset.meta.splits == {"train": 42, "test": 42}
    assert dataset.meta.source["seed"] == 5
    assert main(["data", "info", str(tiny_dir)]) == 0
    out = capsys.readouterr().out
    assert "episodes: 84 (train 42, test 42) of 120 frames at 60 Hz (2.00 s)" in out
    assert "cells (train): 42 of 42 reached, 1-1 reaches per cell" in out
    assert "participant p1: left arm, upper arm 29.0 cm, forearm 28.5 cm" in out


def test_console_script_entry_point(tiny_dir: Path) -> None:
    exe = shutil.which("imureach")
    if exe is None:
        pytest.skip("imureach console script not on PATH (package not installed)")
    result = subprocess.run([exe, "data", "info", str(tiny_dir)], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert "train 42, test 42" in result.stdout


def test_plot_episode_and_coverage(tiny_dir: Path, tmp_path: Path) -> None:
    assert main(["data", "plot", str(tiny_dir), "--episode", "3", "--out", str(tmp_path / "e3.png")]) == 0
    assert_real_png(tmp_path / "e3.png")
    assert main(["data", "plot", str(tiny_dir), "--coverage", "--out", str(tmp_path / "cov.png")]) == 0
    assert_real_png(tmp_path / "cov.png")


def test_plot_unknown_episode_is_refused(tiny_dir: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["data", "plot", str(tiny_dir), "--episode", "999"]) == 2
    assert "episode 999 not in dataset (episode_index runs 0..83)" in capsys.readouterr().err


def test_info_on_a_missing_folder_names_the_fix(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["data", "info", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (
        f"imureach: error: {tmp_path / 'nowhere'}: not a dataset folder (expected dataset.json and "
        "episodes.parquet inside); create one with `imureach simulate --out DIR`"
    )


def test_simulate_refuses_to_overwrite_unless_asked(tiny_dir: Path, capsys: pytest.CaptureFixture) -> None:
    before = (tiny_dir / "dataset.json").read_text()
    assert main(["simulate", "--out", str(tiny_dir), *TINY]) == 2
    assert "already exists; choose another folder, or pass --overwrite to replace it" in capsys.readouterr().err
    assert (tiny_dir / "dataset.json").read_text() == before


def test_unknown_participant_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["simulate", "--out", str(tmp_path / "x"), "--participants", "p1,p9"]) == 2
    assert "unknown participant(s) ['p9']; choose from ['p1', 'p2', 'p3']" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_print_config_round_trips(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    assert main(["simulate", "--print-config", "--seed", "11", "--heldout", "p2,p3", "--cell-size", "0.12"]) == 0
    printed = json.loads(capsys.readouterr().out)
    config = from_dict(SimulatorConfig, printed)
    assert config.seed == 11 and config.board.cell_size_m == 0.12
    assert [p.name for p in config.heldout_participants] == ["p2", "p3"]
    path = tmp_path / "config.json"
    path.write_text(json.dumps(printed))
    assert main(["simulate", "--config", str(path), "--print-config"]) == 0
    assert json.loads(capsys.readouterr().out) == printed


@pytest.mark.slow
def test_demo_runs_every_stage(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "[1/" in out and "imureach demo finished" in out
    dataset = read_dataset(tmp_path / "dataset")
    assert dataset.meta.splits == {"train": 840, "test": 336}
    for name in ("coverage", "episode_0", "episode_1", "episode_2"):
        assert_real_png(tmp_path / "figures" / f"{name}.png")
    assert np.isfinite(dataset.frames(("wrist_x",))).all()
