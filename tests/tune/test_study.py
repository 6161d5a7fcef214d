"""Studies on the embedded storage (a journal file): exact trial counts with several worker
processes, the exported best trial, and a restart after a worker was killed mid-trial."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import optuna
import pytest
import torch
from optuna.storages.journal import JournalFileSymlinkLock
from optuna.trial import TrialState

from imureach.cli import main
from imureach.features.sets import select_channels
from imureach.models.checkpoint import load_checkpoint
from imureach.train.data import episode_arrays, split_by_session
from imureach.tune.export import export_best
from imureach.tune.models import tunable
from imureach.tune.queue import FINISHED, OWNER, count, create_or_resume
from imureach.tune.report import write_report
from imureach.tune.spec import spec_of
from imureach.tune.storage import open_storage
from imureach.tune.worker import load_setup, run_worker, sampler_for
from tests.tune.studies import tiny_spec


def _validation_error_mm(checkpoint, dataset) -> float:
    """The wrist model's mean error over the held-out validation session, recomputed from scratch."""
    _, val = split_by_session(episode_arrays(dataset, "train"), 1)
    features = torch.from_numpy(select_channels(val.imu, checkpoint.model.config.feature_set)).reshape(-1, 18)
    with torch.no_grad():
        predicted = checkpoint.model.predict(features).numpy()
    return float(1000 * np.linalg.norm(predicted - val.wrist.reshape(-1, 3), axis=-1).mean())


@pytest.fixture(scope="module")
def cli_study(small_dataset_dir, tmp_path_factory):
    """`imureach tune` with two local worker processes on a journal file: 4 trials of 2 epochs."""
    out = tmp_path_factory.mktemp("tune")
    code = main(["tune", "--model", "wrist", "--trials", "4", "--epochs", "2", "--data", str(small_dataset_dir),
                 "--workers", "2", "--out", str(out), "--quiet"])
    assert code == 0
    storage = open_storage(str(out / "study.journal"))
    return out, optuna.load_study(study_name="wrist", storage=storage)


def test_the_study_has_exactly_the_requested_trials(cli_study):
    out, study = cli_study
    assert not (out / "workers").exists()  # the workers' error logs go once they ended well
    trials = study.get_trials()
    assert len(trials) == 4 and sorted(t.number for t in trials) == [0, 1, 2, 3]
    assert all(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in trials)
    assert trials[0].params == tunable("wrist").default and trials[0].user_attrs["default"]
    assert len({json.dumps(t.params, sort_keys=True) for t in trials}) == 4


def test_the_exported_best_trial_loads_with_its_reported_error(cli_study, written_dataset):
    out, study = cli_study
    best = json.loads((out / "best.json").read_text())
    trial = min(study.get_trials(states=(TrialState.COMPLETE,)), key=lambda t: t.value)
    assert best["trial"] == trial.number and best["params"] == trial.params
    assert best["source"] == "trial checkpoint"
    checkpoint = load_checkpoint(out / "best")
    assert checkpoint.weights_hash == trial.user_attrs["weights_hash"]
    assert checkpoint.metrics["val_mm"] == pytest.approx(trial.user_attrs["val_mm"])
    assert _validation_error_mm(checkpoint, written_dataset) == pytest.approx(trial.user_attrs["val_mm"], abs=0.01)
    assert best["model_config"]["hidden_sizes"] == [trial.params["width"]] * trial.params["layers"]


def test_the_report_names_the_figures_and_the_best_trials(cli_study):
    out, study = cli_study
    report = json.loads((out / "report" / "best_trials.json").read_text())
    assert report["trials"]["complete"] + report["trials"]["pruned"] == 4
    assert [row["trial"] for row in report["best"]] == [t.number for t in sorted(
        study.get_trials(states=(TrialState.COMPLETE,)), key=lambda t: (t.value, t.number))]
    for figure in ("optimization_history.png", "param_importances.png", "curriculum.png"):
        assert (out / "report" / figure).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_report_leaves_matplotlib_style_alone(cli_study, tmp_path):
    import matplotlib

    _, study = cli_study
    with matplotlib.rc_context({"axes.facecolor": "#123456"}):
        write_report(study, tmp_path)
        assert matplotlib.rcParams["axes.facecolor"] == "#123456"  # Optuna's plots set ggplot's globally


def test_export_retrains_a_trial_whose_checkpoint_is_elsewhere(cli_study, tmp_path):
    out, study = cli_study
    trial = min(study.get_trials(states=(TrialState.COMPLETE,)), key=lambda t: t.value)
    kept = out / "trials" / "wrist" / str(trial.number)
    shutil.move(kept, tmp_path / "kept")  # as if the trial had run on another machine
    try:
        exported = export_best(study, load_setup(spec_of(study), tmp_path), tmp_path)
    finally:
        shutil.move(tmp_path / "kept", kept)
    assert exported.source == "retrained"
    # the same configuration and seed give the trial's weights: its epoch-by-epoch run is one run
    assert load_checkpoint(exported.checkpoint).weights_hash == trial.user_attrs["weights_hash"]


def _wait_for_a_training_trial(storage, name, process, timeout_s=120.0) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert process.poll() is None, "the worker exited before running a trial"
        study_id = storage.get_study_id_from_name(name)
        running = [t for t in storage.get_all_trials(study_id, states=(TrialState.RUNNING,))
                   if OWNER in t.system_attrs and t.intermediate_values]  # mid-training: an epoch reported
        if running:
            return running[0].number
        time.sleep(0.05)
    raise AssertionError("no trial started")


def _study_with_a_worker(spec, tmp_path):
    """A study "w" in a journal file under ``tmp_path``, and a `tune worker` process working on it."""
    url = str(tmp_path / "study.journal")
    storage = open_storage(url)
    create_or_resume(storage, "w", spec)
    worker = subprocess.Popen([sys.executable, "-m", "imureach.cli", "tune", "worker", "--storage", url,
                               "--out", str(tmp_path), "--quiet"], start_new_session=True)
    return storage, worker


def _a_worker_process(url, out):
    """A worker process alone, in its own process group: the entry point `imureach tune` spawns, without the
    command in front (one process start-up, not two; the command's own deaths are in test_processes.py)."""
    run = ("import sys; from imureach.tune.processes import worker_process; "
           "worker_process(sys.argv[1], 'w', sys.argv[2], None, None, int(sys.argv[3]), sys.argv[4])")
    return subprocess.Popen([sys.executable, "-c", run, url, str(out), str(os.getpid()), str(out / "worker.log")],
                            start_new_session=True)


def test_a_killed_worker_loses_only_its_trial_and_a_restart_finishes_the_study(small_dataset_dir, written_dataset,
                                                                              tmp_path):
    spec = tiny_spec(small_dataset_dir, written_dataset, trials=3, epochs=6, heartbeat_s=0.5, grace_s=3.0)
    url = str(tmp_path / "study.journal")
    storage = open_storage(url)
    create_or_resume(storage, "w", spec)
    worker = _a_worker_process(url, tmp_path)
    try:
        victim = _wait_for_a_training_trial(storage, "w", worker)
        lock = JournalFileSymlinkLock(url)  # the journal's write lock, as every process writing it takes it
        lock.acquire()  # killed mid-trial but not mid-write: a killed writer's lock stalls the next for 30 s
    finally:
        os.killpg(worker.pid, signal.SIGKILL)  # the worker and its process group, mid-trial
        worker.wait()
    lock.release()
    assert worker.returncode == -signal.SIGKILL
    setup = load_setup(spec, tmp_path)
    assert run_worker(storage, "w", setup, poll_s=0.2) >= 1  # the restart
    trials = optuna.load_study(study_name="w", storage=storage).get_trials()
    failed = [t for t in trials if t.state is TrialState.FAIL]
    finished = [t for t in trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
    assert [t.number for t in failed] == [victim]
    assert len(finished) == 3 and count(storage, "w", (TrialState.WAITING, TrialState.RUNNING)) == {
        TrialState.WAITING: 0, TrialState.RUNNING: 0}
    again = [t for t in finished if t.user_attrs.get("retry_of") == victim]
    assert len(again) == 1 and again[0].params == failed[0].params
    # rerunning with a larger --trials resumes the same study and tops its queue up
    study, created = create_or_resume(storage, "w", dataclasses.replace(spec, trials=4))
    assert not created and spec_of(study).trials == 4
    assert run_worker(storage, "w", setup) == 1
    assert sum(count(storage, "w", FINISHED).values()) == 4


def test_sampler_seeds_follow_the_study_seed_and_the_trial_number(small_dataset_dir, written_dataset):
    space = tunable("wrist").space

    def draw(seed: int, number: int) -> dict:
        spec = tiny_spec(small_dataset_dir, written_dataset, trials=20, seed=seed)
        study = optuna.create_study(sampler=sampler_for(spec, number))
        trial = study.ask()
        return {name: trial.suggest_float(name, d.low, d.high, log=d.log) for name, d in space.items()
                if isinstance(d, optuna.distributions.FloatDistribution)}

    assert draw(0, 5) == draw(0, 5)
    assert draw(0, 5) != draw(0, 6) and draw(0, 5) != draw(1, 5)


def test_sigterm_hands_the_running_trial_back(small_dataset_dir, written_dataset, tmp_path):
    spec = tiny_spec(small_dataset_dir, written_dataset, trials=3, epochs=6)
    storage, worker = _study_with_a_worker(spec, tmp_path)
    try:
        victim = _wait_for_a_training_trial(storage, "w", worker)
        worker.send_signal(signal.SIGTERM)  # to the command only: it passes the signal on to its workers
        assert worker.wait(timeout=60) == 130
    finally:
        if worker.poll() is None:
            os.killpg(worker.pid, signal.SIGKILL)
    trials = {t.number: t for t in optuna.load_study(study_name="w", storage=storage).get_trials()}
    assert trials[victim].state is TrialState.FAIL
    again = [t for t in trials.values() if t.user_attrs.get("retry_of") == victim]
    assert len(again) == 1 and again[0].state is TrialState.WAITING and again[0].user_attrs["retries"] == 1
    assert count(storage, "w", (TrialState.RUNNING,))[TrialState.RUNNING] == 0  # nothing left running
