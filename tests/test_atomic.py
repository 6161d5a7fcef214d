"""Atomic writes: a writer killed between the two renames of a folder's swap loses nothing."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from imureach.atomic import recover, write_file, write_folder


def _fill(text: str):
    def fill(staging: Path) -> None:
        (staging / "data.txt").write_text(text)
    return fill


def _killed_between_the_renames(target: Path, monkeypatch, write=None) -> None:
    """An overwrite whose process dies right after moving the old folder aside: every rename
    after the first fails, so nothing of the swap's own clean-up runs."""
    real_rename, calls = Path.rename, []

    def rename(self: Path, destination):
        calls.append(self)
        if len(calls) > 1:
            raise KeyboardInterrupt("killed")
        return real_rename(self, destination)

    monkeypatch.setattr(Path, "rename", rename)
    with pytest.raises(KeyboardInterrupt):
        write() if write else write_folder(target, _fill("new"))
    monkeypatch.undo()


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_a_kill_between_the_renames_is_undone_by_the_next_write(tmp_path, monkeypatch):
    target = tmp_path / "out"
    write_folder(target, _fill("old"))
    _killed_between_the_renames(target, monkeypatch)
    assert not target.exists() and [p.name for p in tmp_path.iterdir()] == [f".out.old-{os.getpid()}"]
    write_folder(tmp_path / "other", _fill("x"))  # a write elsewhere leaves it alone
    assert not target.exists()
    write_folder(target, _fill("newer"))
    assert (target / "data.txt").read_text() == "newer"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other", "out"]


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_recover_puts_the_old_copy_back(tmp_path, monkeypatch):
    target = tmp_path / "out"
    write_folder(target, _fill("old"))
    _killed_between_the_renames(target, monkeypatch)
    recover(target)  # what a reader does first
    assert (target / "data.txt").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_a_stale_old_copy_beside_a_finished_write_is_removed(tmp_path):
    target = tmp_path / "out"
    write_folder(target, _fill("new"))
    (tmp_path / ".out.old-99999999").mkdir()  # killed after the second rename, before its clean-up
    (tmp_path / ".out.tmp-99999999").mkdir()  # killed while filling
    recover(target)
    assert (target / "data.txt").read_text() == "new" and [p.name for p in tmp_path.iterdir()] == ["out"]


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_a_running_writers_copies_are_left_alone(tmp_path):
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        write_folder(tmp_path / "out", _fill("new"))
        busy = [tmp_path / f".out.old-{sleeper.pid}", tmp_path / f".out.tmp-{sleeper.pid}"]
        for path in busy:
            path.mkdir()
        recover(tmp_path / "out")
        assert all(path.is_dir() for path in busy)
    finally:
        sleeper.kill()
        sleeper.wait()


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_a_leftover_file_staging_copy_is_removed_by_the_next_write(tmp_path):
    (tmp_path / ".x.json.tmp-99999999").write_text("half")
    write_file(tmp_path / "x.json", lambda staging: staging.write_text("{}"))
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]


@pytest.mark.hostile("failure or kill mid-write", data=True)
def test_a_dataset_left_hidden_by_a_killed_overwrite_is_read_back_and_kept(small_dataset, small_dataset_dir,
                                                                            tmp_path, monkeypatch):
    from imureach.data.dataset import DatasetError, read_dataset, write_dataset

    target = tmp_path / "ds"
    shutil.copytree(small_dataset_dir, target)
    _killed_between_the_renames(target, monkeypatch, write=lambda: write_dataset(small_dataset, target, True))
    assert not target.exists()
    with pytest.raises(DatasetError, match="already exists"):
        write_dataset(small_dataset, target)  # the hidden copy is the dataset: not replaced without --overwrite
    assert read_dataset(target).meta.content_hash == read_dataset(small_dataset_dir).meta.content_hash
