"""Bad input to `imureach tune` fails before any work, with a message naming the fix."""

from __future__ import annotations

import pytest
from optuna.trial import TrialState

from imureach.cli import main
from imureach.tune import storage as storage_module
from imureach.tune.queue import count, create_or_resume, load
from imureach.tune.spec import TuneSpec, spec_of
from imureach.tune.storage import open_storage
from tests.tune.studies import tiny_spec


def _error(capsys, *argv) -> str:
    assert main(list(argv)) == 2
    return capsys.readouterr().err.strip()


@pytest.mark.parametrize("command", [["tune"], ["tune", "create"]])
def test_unknown_model(capsys, tmp_path, command):
    assert _error(capsys, *command, "--model", "elbow", "--out", str(tmp_path)) == (
        "imureach: error: tune: unknown model 'elbow'; choose from ['target', 'wrist']")
    assert list(tmp_path.iterdir()) == []  # refused before making the study file


@pytest.mark.parametrize("command", [["tune"], ["tune", "create"]])
def test_missing_model(capsys, tmp_path, command):
    assert _error(capsys, *command, "--out", str(tmp_path)) == (
        "imureach: error: tune: --model is required (wrist or target)")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("trials", ["0", "-3"])
def test_too_few_trials(capsys, tmp_path, trials):
    assert _error(capsys, "tune", "--model", "wrist", "--trials", trials, "--out", str(tmp_path)) == (
        f"imureach: error: tune: --trials must be at least 1, got {trials}")
    assert list(tmp_path.iterdir()) == []  # refused before simulating anything or making the study file


def test_unsupported_storage_url(capsys, tmp_path):
    assert _error(capsys, "tune", "--model", "wrist", "--storage", "mysql://me:secret@db/tune",
                  "--out", str(tmp_path)) == (
        "imureach: error: storage 'mysql://me:***@db/tune': unsupported scheme 'mysql'; use a journal file path "
        "(e.g. imureach-tune/study.journal), sqlite:///FILE or postgresql://USER:PASSWORD@HOST:PORT/DB")


def test_unreachable_postgres_names_the_url_without_its_password(capsys, tmp_path):
    message = _error(capsys, "tune", "worker", "--storage", "postgresql://me:secret@127.0.0.1:9/tune")
    assert message.startswith("imureach: error: storage 'postgresql://me:***@127.0.0.1:9/tune': cannot open it (")
    assert "secret" not in message and message.endswith("check that the server runs and the URL is "
                                                        "postgresql://USER:PASSWORD@HOST:PORT/DB")


def test_a_missing_driver_gives_the_install_command(monkeypatch):
    monkeypatch.setattr(storage_module.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(ValueError) as error:
        open_storage("postgresql://me@127.0.0.1/tune")
    assert str(error.value) == ("storage 'postgresql://me@127.0.0.1/tune' needs the PostgreSQL driver psycopg: "
                                "pip install 'imureach[postgres]'")


def test_a_worker_on_a_missing_study(capsys, tmp_path):
    url = str(tmp_path / "study.journal")
    open_storage(url)  # an empty journal
    assert _error(capsys, "tune", "worker", "--storage", url, "--study", "nope") == (
        "imureach: error: no study 'nope' in this storage (studies: none); create it first with `imureach tune` "
        "or `imureach tune create`")


@pytest.mark.parametrize("command", ["worker", "report", "export"])
def test_joining_a_study_file_that_does_not_exist(capsys, tmp_path, command):
    url = tmp_path / "study.journal"
    assert _error(capsys, "tune", command, "--storage", str(url)) == (
        f"imureach: error: {url}: no study file here; create a study with `imureach tune` (or `imureach tune create`), "
        "or pass its --storage")
    assert not url.exists()


def test_a_storage_folder_instead_of_a_file(capsys, tmp_path):
    assert _error(capsys, "tune", "report", "--storage", str(tmp_path)) == (
        f"imureach: error: storage '{tmp_path}' is a folder; give the journal file in it, e.g. "
        f"{tmp_path / 'study.journal'}")


def test_resuming_a_study_with_other_data_is_refused(small_dataset_dir, written_dataset, tmp_path):
    storage = open_storage(str(tmp_path / "study.journal"))
    create_or_resume(storage, "w", tiny_spec(small_dataset_dir, written_dataset, 2))
    other = tiny_spec(small_dataset_dir, written_dataset, 2, seed=5)
    with pytest.raises(ValueError) as error:
        create_or_resume(storage, "w", other)
    assert str(error.value) == ("study 'w' exists with another seed (0, not 5); resume it with the same options, "
                                "or choose a new --study name")


def test_spec_checks():
    with pytest.raises(ValueError, match=r"^tune: the target model needs a wrist model \(--wrist CKPT\)$"):
        TuneSpec(model="target", data="d", data_hash="h", trials=2)
    with pytest.raises(ValueError, match=r"^tune: need 0 < heartbeat_s < grace_s, got 10.0 and 5.0$"):
        TuneSpec(model="wrist", data="d", data_hash="h", trials=2, grace_s=5.0)


def test_resuming_with_fewer_trials_is_refused(small_dataset_dir, written_dataset, tmp_path):
    storage = open_storage(str(tmp_path / "study.journal"))
    create_or_resume(storage, "w", tiny_spec(small_dataset_dir, written_dataset, 5))
    with pytest.raises(ValueError) as error:
        create_or_resume(storage, "w", tiny_spec(small_dataset_dir, written_dataset, 2))
    assert str(error.value) == ("--trials can only grow: study 'w' already has 5 trials queued or finished; "
                                "resume it with --trials 5 or more")
    assert spec_of(load(storage, "w")).trials == 5 and count(storage, "w", (TrialState.WAITING,)) == {
        TrialState.WAITING: 5}
