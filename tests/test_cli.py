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
from imureach.models.checkpoint import load_checkpoint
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
    # every stage as the README's demo runs it, on the tiny training profile (the default, quick,
    # is the README's own command: benchmarks time it)
    assert main(["demo", "--out", str(tmp_path), "--profile", "tiny"]) == 0
    out = capsys.readouterr().out
    assert "[1/" in out and "[6/6]" in out and "imureach demo finished" in out
    assert json.loads((tmp_path / "demo.json").read_text()) == {"seed": 0, "profile": "tiny", "torso": False}
    dataset = read_dataset(tmp_path / "dataset")
    assert dataset.meta.splits == {"train": 84, "test": 42}  # the tiny profile's smoke run: the tiny campaign
    for name in ("coverage", "episode_0", "episode_1", "episode_2"):
        assert_real_png(tmp_path / "figures" / f"{name}.png")
    assert np.isfinite(dataset.frames(("wrist_x",))).all()
    # the cell-posterior model on the wrist model chosen on the held-out session: evaluated beside the
    # others (its distribution scored), and the robot on it, without and with calibration
    chosen = json.loads((tmp_path / "models" / "chosen.json").read_text())
    posterior = load_checkpoint(tmp_path / "models" / chosen["posterior"])
    assert posterior.kind == "posterior" and posterior.wrist.kind == {"wrist": "wrist", "armvec": "armvec"}[
        chosen["wrist_kind"]]
    evaluated = {r["name"]: r for r in json.loads((tmp_path / "evaluation" / "results.json").read_text())}
    name = next(n for n in evaluated if n.startswith("posterior[raw+positions:all] on "))
    assert 0.0 <= evaluated[name]["posterior"]["regions"]["pooled"][1] <= 1.0 and name in out
    studies = {folder: json.loads((tmp_path / folder / "results.json").read_text())
               for folder in ("rendezvous", "rendezvous-posterior", "rendezvous-posterior-calibrated")}
    assert studies["rendezvous"]["model"] == str(tmp_path / "models" / chosen["target"])
    assert studies["rendezvous-posterior"]["model"] == str(tmp_path / "models" / chosen["posterior"])
    assert [s["config"]["self_calibrate"] for s in studies.values()] == [False, False, True]
    assert all(len(s["trials"]) == 2 * 2 * 3 for s in studies.values())  # 2 reaches, 2 robots, 3 participants


def test_the_demo_with_the_torso_band_simulates_the_same_campaign_with_it(tmp_path: Path) -> None:
    # (`imureach demo --torso` end to end is run by hand; every stage's torso path
    # has its own test: the campaign, torso training, the three-band device, the study's --torso)
    import dataclasses

    from imureach.demo import DemoContext, demo_campaign

    for profile in ("tiny", "quick"):
        two_band = demo_campaign(DemoContext(out=tmp_path, seed=3, profile=profile))
        torso = demo_campaign(DemoContext(out=tmp_path, seed=3, profile=profile, torso=True))
        assert torso.torso.enabled and not two_band.torso.enabled
        assert dataclasses.replace(torso, torso=two_band.torso) == two_band


def test_train_evaluate_and_baselines_from_the_command_line(tiny_dir: Path, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture) -> None:
    wrist, target = tmp_path / "wrist", tmp_path / "target"
    common = ["--data", str(tiny_dir), "--epochs", "2", "--no-curriculum", "--quiet"]
    assert main(["train", "wrist", *common, "--out", str(wrist), "--hidden", "32,32"]) == 0
    assert "parameters, curriculum complete (100% of time steps admitted)" in capsys.readouterr().out
    assert main(["train", "target", *common, "--out", str(target), "--wrist", str(wrist), "--window", "20",
                 "--branches", "2", "--rows", "1", "--hidden-size", "8"]) == 0
    capsys.readouterr()
    assert main(["baselines", "--data", str(tiny_dir), "--wrist", str(wrist), "--model", str(target),
                 "--window", "20", "--out", str(tmp_path / "eval")]) == 0
    out = capsys.readouterr().out
    results = {r["name"]: r for r in json.loads((tmp_path / "eval" / "results.json").read_text())}
    assert set(results) == {"lstm_pos[positions]", "mean_target", "min_jerk", "nearest_neighbour", "filter_fk"}
    for name, result in results.items():
        assert f"{name:34s}" in out and f"{result['mean_mm']:8.1f}" in out
    assert results["lstm_pos[positions]"]["by_time_mean_mm"][18] is None  # no prediction before H - 1
    assert results["lstm_pos[positions]"]["by_time_mean_mm"][19] is not None
    assert_real_png(tmp_path / "eval" / "error_over_time.png")
    assert_real_png(tmp_path / "eval" / "error_over_motion.png")
    assert_real_png(tmp_path / "eval" / "heatmap_lstm_pos_positions.png", min_size=200)


def test_incomplete_curriculum_exits_3_with_advice(tiny_dir: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture) -> None:
    code = main(["train", "wrist", "--data", str(tiny_dir), "--out", str(tmp_path / "w"), "--epochs", "1",
                 "--hidden", "8", "--quiet"])
    assert code == 3
    assert ("the curriculum is incomplete: the run ran out of epochs before admitting every time step; "
            "raise --epochs, --curriculum-block or --curriculum-threshold") in capsys.readouterr().err


def test_an_interrupted_run_is_not_overwritten_without_resume(tiny_dir: Path, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture) -> None:
    (tmp_path / ".w.training").mkdir()
    assert main(["train", "wrist", "--data", str(tiny_dir), "--out", str(tmp_path / "w"), "--quiet"]) == 2
    assert (f"{tmp_path / '.w.training'} holds an interrupted run; pass --resume to continue it or delete it"
            in capsys.readouterr().err)


@pytest.mark.parametrize("loaded, frozen", [(False, True), (True, False)])
def test_the_console_script_freezes_the_heap_unless_an_extension_counts_leaks(monkeypatch, loaded: bool,
                                                                              frozen: bool) -> None:
    # freezing spares the exit's collection over torch's objects; nanobind (roboticstoolbox) would then
    # report every object it left as a leak, so a command that loaded it exits as before
    import gc
    import sys
    import types

    import imureach.cli as cli

    calls = []
    monkeypatch.setattr(cli, "main", lambda: 0)
    monkeypatch.setattr(gc, "freeze", lambda: calls.append("freeze"))
    if loaded:
        monkeypatch.setitem(sys.modules, "roboticstoolbox", types.ModuleType("roboticstoolbox"))
    else:
        monkeypatch.delitem(sys.modules, "roboticstoolbox", raising=False)
    with pytest.raises(SystemExit) as exited:
        cli.run()
    assert exited.value.code == 0 and calls == (["freeze"] if frozen else [])
