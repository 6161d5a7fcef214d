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
from imureach.stream import threads as threads_module
from imureach.stream.threads import ENV_VARS, onnx_session_options, pin_threads


@pytest.fixture
def unpinned(monkeypatch: pytest.MonkeyPatch):
    """PyTorch at two threads, as a default pool on 2 cores; the process's settings restored after.
    Yields the inter-op pool sizes the command asks for: PyTorch sizes that pool once per process, so
    the tests record the request instead of sizing it (whichever test ran first in a worker would
    fix it for the rest)."""
    for name in ENV_VARS:
        monkeypatch.delenv(name, raising=False)  # restored at teardown, whatever pin_threads sets
    monkeypatch.setattr(signal, "signal", lambda *_: None)  # the commands' handlers stay out of pytest
    interop: list[int] = []
    monkeypatch.setattr(threads_module, "_set_interop_threads", lambda _torch, count: interop.append(count))
    previous = torch.get_num_threads()
    torch.set_num_threads(2)
    yield interop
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
    assert unpinned == [1]  # the inter-op pool too
    assert all(os.environ[name] == "1" for name in ENV_VARS)
    assert len(sessions) == 2  # the target model's and its wrist model's
    for built in sessions:
        options = built.session.get_session_options()
        assert (options.intra_op_num_threads, options.inter_op_num_threads) == (1, 1)


def test_stream_threads_are_configurable(unpinned, sessions: list, exported_copy: Path, small_dataset_dir: Path,
                                         tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    torch.set_num_threads(1)
    assert _stream(exported_copy, small_dataset_dir, tmp_path / "out.jsonl", "--threads", "2") == 0
    assert torch.get_num_threads() == 2 and unpinned == [2]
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
    assert torch.get_num_threads() == 1 and unpinned == [1]
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"


def test_session_options_carry_the_thread_count() -> None:
    one, default = onnx_session_options(1), onnx_session_options(None)
    assert (one.intra_op_num_threads, one.inter_op_num_threads) == (1, 1)
    assert (default.intra_op_num_threads, default.inter_op_num_threads) == (0, 0)  # ONNX Runtime: one per core
    with pytest.raises(InputError, match="expected a whole number of threads from 1 to 256"):
        pin_threads(True)


class _Torch:
    """A stand-in for torch's inter-op pool: sized once, as PyTorch's is."""

    def __init__(self, threads: int, sized: bool) -> None:
        self.threads, self.sized = threads, sized

    def get_num_interop_threads(self) -> int:
        return self.threads

    def set_num_interop_threads(self, threads: int) -> None:
        if self.sized:
            raise RuntimeError("Error: cannot set number of interop threads after parallel work has started")
        self.threads, self.sized = threads, True


def test_the_inter_op_pool_is_sized_once_and_left_with_a_warning_after(caplog: pytest.LogCaptureFixture) -> None:
    fresh = _Torch(4, sized=False)
    threads_module._set_interop_threads(fresh, 1)
    assert (fresh.threads, fresh.sized) == (1, True)
    threads_module._set_interop_threads(fresh, 1)  # as asked already: nothing to do, nothing said
    assert not caplog.records
    threads_module._set_interop_threads(fresh, 2)
    assert fresh.threads == 1 and "PyTorch's inter-op pool already has 1 threads; left as it is" in caplog.text
