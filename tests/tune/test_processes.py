"""Local worker processes: they die with the command that started them, and a worker that fails
is reported with how it ended and its error."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from imureach.errors import InputError
from imureach.tune.processes import WorkerLog, exit_description
from imureach.tune.queue import count, create_or_resume
from imureach.tune.run import run_local_workers
from imureach.tune.storage import open_storage
from tests.tune.studies import tiny_spec
from tests.tune.test_study import _wait_for_a_training_trial


@pytest.mark.hostile("killed or failing tuning worker")
def test_a_failing_worker_is_reported_with_its_exit_code_and_error(small_dataset_dir, written_dataset, tmp_path,
                                                                   capsys):
    url = str(tmp_path / "study.journal")
    spec = tiny_spec(small_dataset_dir, written_dataset, trials=1)
    create_or_resume(open_storage(url), "w", spec)
    missing = tmp_path / "elsewhere"
    with pytest.raises(InputError) as info:
        run_local_workers(url, "w", tmp_path, 1, 1, progress=False, data=missing)
    error = (f"imureach: error: {missing}: the study's dataset is not on this machine; copy it here and pass --data "
             f"DIR (content hash {spec.data_hash})")
    log = tmp_path / "workers" / f"{os.getpid()}-0.log"
    assert str(info.value) == (f"worker imureach-tune-0 stopped with exit code 2: {error} (its error output: "
                               f"{log}); fix it and rerun the same command to resume the study")
    assert log.read_text() == error + "\n"
    assert capsys.readouterr().err == error + "\n"  # shown as the worker wrote it, not only in the file


def test_how_a_worker_ended():
    assert exit_description(-signal.SIGKILL) == "was killed by SIGKILL (by hand, or by the system when memory ran out)"
    assert exit_description(-signal.SIGSEGV) == "was killed by SIGSEGV"
    assert exit_description(1) == "stopped with exit code 1"


def test_the_log_is_forwarded_in_whole_lines_and_its_last_line_quoted(tmp_path):
    log, shown = WorkerLog(tmp_path / "w.log"), []
    log.forward(shown.append)  # no file yet
    (tmp_path / "w.log").write_text("Traceback\n  File x\nValueErr")
    log.forward(shown.append)
    with open(tmp_path / "w.log", "a") as handle:
        handle.write("or: boom\n\n")
    log.forward(shown.append)
    log.forward(shown.append, final=True)
    assert shown == ["Traceback\n  File x\n", "ValueError: boom\n"]
    assert log.last_line() == "ValueError: boom"


def _children(pid: int) -> list[int]:
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"  # a zombie has exited
    except OSError:
        return False


@pytest.mark.hostile("killed or failing tuning worker")
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds the worker through /proc")
def test_a_worker_dies_with_its_killed_parent_and_hands_its_trial_back(small_dataset_dir, written_dataset, tmp_path):
    spec = tiny_spec(small_dataset_dir, written_dataset, trials=2, epochs=6)
    url = str(tmp_path / "study.journal")
    storage = open_storage(url)
    create_or_resume(storage, "w", spec)
    parent = subprocess.Popen([sys.executable, "-m", "imureach.cli", "tune", "worker", "--storage", url, "--out",
                               str(tmp_path), "--quiet"], start_new_session=True)
    try:
        victim = _wait_for_a_training_trial(storage, "w", parent)
        workers = [pid for pid in _children(parent.pid)
                   if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()]
        assert len(workers) == 1
        parent.kill()  # kill -9: the parent cannot pass anything on
        parent.wait()
        deadline = time.monotonic() + 10
        while _running(workers[0]) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _running(workers[0]), "the worker outlived its parent by 10 s"
    finally:
        os.killpg(parent.pid, signal.SIGKILL)
    trials = {t.number: t for t in optuna.load_study(study_name="w", storage=storage).get_trials()}
    assert trials[victim].state is TrialState.FAIL  # handed back, as on SIGTERM
    again = [t for t in trials.values() if t.user_attrs.get("retry_of") == victim]
    assert len(again) == 1 and again[0].state is TrialState.WAITING
    assert count(storage, "w", (TrialState.RUNNING,))[TrialState.RUNNING] == 0
    log = next((tmp_path / "workers").glob("*.log")).read_text()
    assert re.search(rf"the command that started it \(process {parent.pid}\) is gone; handing the trial back", log)
