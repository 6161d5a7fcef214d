"""Every writing command leaves a dataset, a checkpoint or a file at its --out as it was, and
outputs are told apart by their marker files."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from imureach import demo
from imureach.cli import main
from imureach.errors import InputError
from imureach.outputs import (
    DATASET,
    DEMO,
    EVALUATION,
    RECORDING,
    REPORT,
    TARGET,
    TUNING,
    WRIST,
    check_into,
    check_replace,
    what_is,
)

COMMANDS = {  # each writes into (or replaces) --out; every one refuses before any work
    "tune": ["tune", "--model", "wrist", "--data", "DATA"],
    "tune create": ["tune", "create", "--model", "wrist", "--data", "DATA"],
    "tune worker": ["tune", "worker"],
    "tune export": ["tune", "export"],
    "tune report": ["tune", "report", "--storage", "x.journal"],
    "reproduce": ["reproduce"],
    "rendezvous": ["rendezvous", "--model", "CKPT"],
    "demo": ["demo"],
}


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.hostile("output over existing files", data=True)
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_no_command_writes_into_a_dataset_or_a_file(command, small_dataset_dir, saved_target_dir, tmp_path, capsys):
    args = [str(small_dataset_dir) if a == "DATA" else str(saved_target_dir) if a == "CKPT" else a
            for a in COMMANDS[command]]
    dataset = tmp_path / "ds"
    shutil.copytree(small_dataset_dir, dataset)
    before = _tree(dataset)
    assert main([*args, "--out", str(dataset)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"imureach: error: {dataset}: holds a dataset (dataset.json), not ") and err.count("\n") == 1
    assert f"; {command} would write into it: choose another --out (a new or empty folder, or " in err
    assert _tree(dataset) == before
    path = tmp_path / "notes.txt"
    path.write_text("mine")
    assert main([*args, "--out", str(path)]) == 2
    assert f"{path}: exists and is a file; {command} --out names the folder for " in capsys.readouterr().err
    assert path.read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == ["ds", "notes.txt"]


def test_kinds_are_told_by_their_marker(saved_wrist_dir, saved_target_dir, small_dataset_dir, tmp_path):
    assert what_is(small_dataset_dir) == DATASET
    assert what_is(saved_wrist_dir) == WRIST and what_is(saved_target_dir) == TARGET
    for name, marker, kind in (("rec", "recording.json", RECORDING), ("tune", "study.journal", TUNING),
                               ("report", ".cache", REPORT), ("eval", "results.json", EVALUATION)):
        (tmp_path / name).mkdir()
        (tmp_path / name / marker).write_text("{}")
        assert what_is(tmp_path / name) == kind
    (tmp_path / "report" / "results.json").write_text("{}")
    assert what_is(tmp_path / "report") == REPORT  # the most specific marker wins
    assert what_is(tmp_path / "missing") is None and what_is(tmp_path / "rec" / "recording.json") is None


@pytest.mark.hostile("output over existing files", data=True)
def test_replacing_needs_the_same_kind_and_overwrite(saved_wrist_dir, tmp_path):
    check_replace(tmp_path / "new", WRIST, overwrite=False)
    (tmp_path / "empty").mkdir()
    check_replace(tmp_path / "empty", WRIST, overwrite=False)
    check_replace(saved_wrist_dir, WRIST, overwrite=True)
    with pytest.raises(InputError, match="pass --overwrite to replace it"):
        check_replace(saved_wrist_dir, WRIST, overwrite=False)
    with pytest.raises(InputError, match="holds a wrist checkpoint"):
        check_replace(saved_wrist_dir, TARGET, overwrite=True)
    (tmp_path / "odd").mkdir()
    (tmp_path / "odd" / "checkpoint.json").write_text('{"kind": "other"}')
    with pytest.raises(InputError, match=r"holds a checkpoint of unknown kind \(checkpoint.json\)"):
        check_into(tmp_path / "odd", EVALUATION)


@pytest.mark.hostile("output over existing files", data=True)
def test_the_demo_writes_only_into_a_new_empty_or_demo_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(demo, "STAGES", [])
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "dataset").mkdir()  # e.g. the user's own dataset/, which the demo would replace
    with pytest.raises(InputError, match=re.escape(f"{mine}: holds other files (1 entry), not a demo folder; "
                                                   "demo would write into it")):
        demo.run_demo(mine)
    assert sorted(p.name for p in mine.iterdir()) == ["dataset"]
    assert demo.run_demo(tmp_path / "new") == 0 and what_is(tmp_path / "new") == DEMO
    (tmp_path / "new" / "dataset").mkdir()
    assert demo.run_demo(tmp_path / "new") == 0  # an earlier demo's folder is the demo's own
    capsys.readouterr()
