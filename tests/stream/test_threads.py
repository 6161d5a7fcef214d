"""`imureach stream` and `imureach robot` pin the compute libraries' threads (one by default)."""

from __future__ import annotations

import os
import shutil
import signal
import socket
from pathlib import Path

import pytest
import torch

from imureach.cli import main
from imureach.errors import InputError
from imureach.stream import runtime
from imureach.stream.threads import ENV_VARS, onnx_session_options, pin_threads


@pytest.fixture
def unpinned(monkeypatch: pytest.MonkeyPatch):
    """PyTorch at two threads, as a default pool on 2 cores; the process's settings restored after."""
    for name in ENV_VARS:
        monkeypatch.delenv(name, raising=False)  # restored at teardown, whatever pin_threads sets
    monkeypatch.setattr(signal, "signal", lambda *_: None)  # the commands' handlers stay out of pytest
    previous = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(previous)


@pytest.fixture
def sessions(monkeypatch: pytest.MonkeyPatch) -> list:
    """Every OnnxRuntime the command builds, as built."""
    built = []
    original = runtime.OnnxRuntime.__init__

    def record(self, *args, **kwargs):
        original(self, *args, **kwargs)
        built.append(self)

    monkeypatch.setattr(runtime.OnnxRuntime, "__init__", record)
    return built


@pytest.fixture
def exported_copy(saved_target_dir: Path, tmp_path: Path) -> Path:
    folder = Path(shutil.copytree(saved_target_dir, tmp_path / "target"))
    assert main(["export", str(folder)]) == 0
    return folder


def _stream(model: Path, dataset: Path, out: Path, *extra: str) -> int:
    return main(["stream", "--source", f"replay:{dataset}", "--model", str(model), "--runtime", "onnx",
                 "--onset", "none", "--sink", f"jsonl:{out}", "--count", "30", *extra])


def test_stream_runs_on_one_thread_by_default(unpinned, sessions: list, exported_copy: Path, small_dataset_dir: Path,
                                              tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert torch.get_num_threads() == 2
    assert _stream(exported_copy, small_dataset_dir, tmp_path / "out.jsonl") == 0
    assert "predictions 30" in capsys.readouterr().err
    assert torch.get_num_threads() == 1
    assert torch.get_num_interop_threads() == 1
    assert all(os.environ[name] == "1" for name in ENV_VARS)
    assert len(sessions) == 2  # the target model's and its wrist model's
    for built in sessions:
        options = built.session.get_session_options()
        assert (options.intra_op_num_threads, options.inter_op_num_threads) == (1, 1)


def test_stream_threads_are_configurable(unpinned, sessions: list, exported_copy: Path, small_dataset_dir: Path,
                                         tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    torch.set_num_threads(1)
    assert _stream(exported_copy, small_dataset_dir, tmp_path / "out.jsonl", "--threads", "2") == 0
    assert torch.get_num_threads() == 2
    assert os.environ["OMP_NUM_THREADS"] == "2"
    for built in sessions:
        options = built.session.get_session_options()
        assert (options.intra_op_num_threads, options.inter_op_num_threads) == (2, 2)


@pytest.mark.parametrize("threads", ["0", "-1", "100000"])
def test_a_bad_thread_count_is_refused(unpinned, exported_copy: Path, small_dataset_dir: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture, threads: str) -> None:
    assert _stream(exported_copy, small_dataset_dir, tmp_path / "out.jsonl", "--threads", threads) == 2
    assert capsys.readouterr().err == (f"imureach: error: --threads {int(threads)}: expected a whole number of "
                                       "threads from 1 to 256 (default 1: one sample at a time gains nothing "
                                       "from more)\n")
    assert not (tmp_path / "out.jsonl").exists()


def test_robot_runs_on_one_thread_by_default(unpinned, capsys: pytest.CaptureFixture) -> None:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    assert main(["robot", "--sub", f"tcp://127.0.0.1:{port}", "--duration", "0.2"]) == 0
    assert "robot stopped" in capsys.readouterr().err
    assert torch.get_num_threads() == 1
    assert torch.get_num_interop_threads() == 1
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"


def test_session_options_carry_the_thread_count() -> None:
    one, default = onnx_session_options(1), onnx_session_options(None)
    assert (one.intra_op_num_threads, one.inter_op_num_threads) == (1, 1)
    assert (default.intra_op_num_threads, default.inter_op_num_threads) == (0, 0)  # ONNX Runtime: one per core
    with pytest.raises(InputError, match="expected a whole number of threads from 1 to 256"):
        pin_threads(True)
