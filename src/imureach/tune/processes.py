"""Worker processes on this machine: spawned by `imureach tune` (or `tune worker --workers N`),
their error output kept in a file and shown as it grows, and stopped when their parent dies.

A worker whose parent is gone (killed outright, even by kill -9) stops as on SIGTERM: it hands
its trial back and exits. A worker that fails is reported with its exit status and the last line
of its error output, which stays in ``OUT/workers/``.
"""

from __future__ import annotations

import faulthandler
import gc
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

LOGS = "workers"  # under the output folder: each worker's error output
FOLLOW_POLL_S = 0.5  # how often a worker checks that its parent is alive
FOLLOW_GRACE_S = 60.0  # after its parent died, time to hand the trial back before the worker exits anyway


def worker_process(url: str, name: str, out: str, data: str | None, wrist: str | None, parent: int,
                   log: str) -> None:
    """Entry point of a spawned worker: one torch thread (N workers share the cores), error output
    to ``log``; stops when process ``parent`` is gone."""
    import optuna
    import torch

    from imureach.errors import ImureachError, os_error_message
    from imureach.tune.queue import load
    from imureach.tune.spec import spec_of
    from imureach.tune.storage import open_storage
    from imureach.tune.worker import interrupt, load_setup, run_worker

    _stderr_to(Path(log))
    faulthandler.enable()  # a crash in native code leaves its traceback in the log
    torch.set_num_threads(1)
    optuna.logging.set_verbosity(logging.WARNING)
    signal.signal(signal.SIGTERM, interrupt)
    follow_parent(parent)
    try:
        storage = open_storage(url)
        setup = load_setup(spec_of(load(storage, name)), Path(out), Path(data) if data else None,
                           Path(wrist) if wrist else None)
        run_worker(storage, name, setup)
    except KeyboardInterrupt:
        raise SystemExit(130) from None
    except (ImureachError, OSError) as error:  # bad input, as the command line says it: one line
        message = os_error_message(error) if isinstance(error, OSError) else str(error)
        print(f"imureach: error: {message}", file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        # The process ends here: without this, the interpreter's shutdown collections walk torch's
        # ~300,000 objects for 1-2 s before the worker exits (and its command can go on)
        gc.freeze()


def _stderr_to(log: Path) -> None:
    """File descriptor 2 (Python's and native code's error output) appends to ``log``."""
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.dup2(fd, 2)
    os.close(fd)


def follow_parent(parent: int, poll_s: float = FOLLOW_POLL_S, grace_s: float = FOLLOW_GRACE_S) -> threading.Thread:
    """A thread that, once process ``parent`` is no longer this process's parent (it died and this
    one was handed to another), sends SIGTERM to this process, and exits it ``grace_s`` later."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        print(f"worker {os.getpid()}: the command that started it (process {parent}) is gone; handing the trial "
              "back and stopping", file=sys.stderr, flush=True)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(grace_s)
        os._exit(1)

    thread = threading.Thread(target=watch, name="follow-parent", daemon=True)
    thread.start()
    return thread


class WorkerLog:
    """A worker's error output, in a file: forwarded line by line as it grows; its tail quoted."""

    def __init__(self, path: Path) -> None:
        self.path, self._offset, self._partial = path, 0, ""

    def forward(self, write: Callable[[str], None], final: bool = False) -> None:
        """Pass the complete lines written since the last call to ``write`` (all, when ``final``)."""
        try:
            with open(self.path, "rb") as handle:
                handle.seek(self._offset)
                data = handle.read()
        except FileNotFoundError:
            return
        self._offset += len(data)
        text = self._partial + data.decode(errors="replace")
        done, _, self._partial = text.rpartition("\n") if not final else (text, "", "")
        if done:
            write(done.rstrip("\n") + "\n")

    def last_line(self) -> str:
        try:
            with open(self.path, "rb") as handle:
                handle.seek(max(0, self.path.stat().st_size - 8192))
                lines = [line.strip() for line in handle.read().decode(errors="replace").splitlines()]
        except FileNotFoundError:
            return ""
        return next((line for line in reversed(lines) if line), "")


def exit_description(code: int | None) -> str:
    """How a worker process ended, from its exit code (negative: the signal that killed it)."""
    if code is None:
        return "is still running"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        why = " (by hand, or by the system when memory ran out)" if name == "SIGKILL" else ""
        return f"was killed by {name}{why}"
    return f"stopped with exit code {code}"


def failure(process: multiprocessing.process.BaseProcess, log: WorkerLog) -> str:
    """One worker's failure, as a clause: how it ended and its last line of error output."""
    line = log.last_line()
    said = f": {line}" if line else " and wrote no error"
    return f"worker {process.name} {exit_description(process.exitcode)}{said} (its error output: {log.path})"


def spawn_workers(n: int, url: str, name: str, out: Path, data: Path | None = None,
                  wrist: Path | None = None) -> list[tuple[multiprocessing.process.BaseProcess, WorkerLog]]:
    """Start ``n`` worker processes on the study (spawned: no forked torch or storage state), each
    with its log of error output under ``out/workers``."""
    context = multiprocessing.get_context("spawn")
    folder = Path(out) / LOGS
    folder.mkdir(parents=True, exist_ok=True)
    started = []
    for i in range(n):
        log = WorkerLog(folder / f"{os.getpid()}-{i}.log")
        log.path.unlink(missing_ok=True)
        args = (url, name, str(out), str(data) if data else None, str(wrist) if wrist else None, os.getpid(),
                str(log.path))
        process = context.Process(target=worker_process, args=args, name=f"imureach-tune-{i}")
        process.start()
        started.append((process, log))
    return started


def clean_up(workers: list[tuple[multiprocessing.process.BaseProcess, WorkerLog]]) -> None:
    """Remove the logs of the workers that ended well (finished, or stopped by Ctrl-C or SIGTERM)."""
    for process, log in workers:
        if process.exitcode in (0, 130):
            log.path.unlink(missing_ok=True)
    try:
        (workers[0][1].path.parent).rmdir()  # only when empty: other commands' workers may share it
    except (OSError, IndexError):
        pass
