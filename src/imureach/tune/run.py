"""`imureach tune`: create (or resume) a study, run local workers on it, export the best trial."""

from __future__ import annotations

import signal
import sys
from multiprocessing.connection import wait
from pathlib import Path

from optuna.trial import TrialState
from tqdm import tqdm

from imureach.errors import InputError
from imureach.tune.export import Exported, export_best
from imureach.tune.processes import clean_up, failure, spawn_workers
from imureach.tune.queue import FINISHED, count, create_or_resume, load
from imureach.tune.spec import TuneSpec, spec_of
from imureach.tune.storage import open_storage, redact
from imureach.tune.worker import interrupt, load_setup


def tune(spec: TuneSpec, name: str, url: str, workers: int, out: Path, progress: bool = True) -> Exported:
    """Run ``workers`` processes until the study has ``spec.trials`` finished trials; export the best."""
    if workers < 1:
        raise InputError(f"tune: --workers must be at least 1, got {workers}")
    storage = open_storage(url)
    _, created = create_or_resume(storage, name, spec)
    done = sum(count(storage, name, FINISHED).values())
    print(f"{'created' if created else 'resuming'} study {name!r} in {redact(url)}: {done} of {spec.trials} trials "
          f"finished; {workers} worker(s) on this machine")
    run_local_workers(url, name, out, workers, spec.trials, progress)
    study = load(storage, name)
    return export_best(study, load_setup(spec_of(study), out), out)


def run_local_workers(url: str, name: str, out: Path, workers: int, trials: int, progress: bool = True,
                      data: Path | None = None, wrist: Path | None = None) -> None:
    """Spawn the workers and show the study's progress, and their error output, until they have all exited."""
    storage = open_storage(url)
    started = spawn_workers(workers, url, name, out, data, wrist)
    processes = [process for process, _ in started]
    bar = tqdm(total=trials, desc=f"tune {name}", unit="trial", disable=not progress)
    previous = signal.signal(signal.SIGTERM, interrupt)  # SIGTERM stops the workers as Ctrl-C does
    try:
        while alive := [p.sentinel for p in processes if p.is_alive()]:
            _update(bar, count(storage, name))
            _forward(started)
            wait(alive, timeout=1.0)  # a second, or until a worker exits
    except KeyboardInterrupt:
        _stop(processes)
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
        _update(bar, count(storage, name))
        _forward(started, final=True)
        bar.close()
        clean_up(started)  # a failed worker's log stays, for the message below
    broken = [failure(process, log) for process, log in started if process.exitcode != 0]
    if broken:
        raise InputError(f"{'; '.join(broken)}; fix it and rerun the same command to resume the study")


def _forward(started, final: bool = False) -> None:
    """The workers' new lines of error output, on this process's (above the progress bar)."""
    for _, log in started:
        log.forward(lambda text: tqdm.write(text, file=sys.stderr, end=""), final)


def _stop(processes) -> None:
    """Stop every worker and let it hand its trial back (a worker that already has ignores this)."""
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(timeout=60)


def _update(bar: tqdm, counts: dict[TrialState, int]) -> None:
    bar.n = counts[TrialState.COMPLETE] + counts[TrialState.PRUNED]
    bar.set_postfix(running=counts[TrialState.RUNNING], pruned=counts[TrialState.PRUNED],
                    failed=counts[TrialState.FAIL], refresh=False)
    bar.refresh()
