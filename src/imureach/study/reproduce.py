"""``imureach reproduce``: the paper's whole study on one dataset, as a report."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from pathlib import Path

from imureach.config import to_dict
from imureach.data.dataset import read_dataset, write_dataset
from imureach.errors import InputError
from imureach.outputs import REPORT, check_into
from imureach.sim.simulator import simulate_dataset
from imureach.study.jobs import plan_jobs
from imureach.study.profiles import PROFILES, StudyProfile
from imureach.study.report import write_report
from imureach.study.runner import run_jobs
from imureach.train.curriculum import THRESHOLD_RULES

CACHE = ".cache"


def study_dataset(profile: StudyProfile, cache: Path) -> Path:
    """The profile's simulated dataset, generated once and reused while the config is unchanged."""
    digest = hashlib.sha256(json.dumps(to_dict(profile.simulator), sort_keys=True).encode()).hexdigest()[:12]
    path = cache / f"dataset-{digest}"
    if not (path / "dataset.json").exists():
        write_dataset(simulate_dataset(profile.simulator), path, overwrite=True)
    return path


def study_profile(name: str, seeds: int | None = None, wrist_threshold: str | None = None,
                  wrist_kind: str = "wrist") -> StudyProfile:
    """The profile called ``name``, with ``seeds`` seeds, the wrist threshold rule if given, and the
    target models on the wrist model ``wrist_kind``."""
    if name not in PROFILES:
        raise InputError(f"unknown profile {name!r}; choose from {sorted(PROFILES)}")
    if seeds is not None and (isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1):
        raise InputError(f"--seeds must be at least 1, got {seeds}")
    if wrist_threshold is not None and wrist_threshold not in THRESHOLD_RULES:
        raise InputError(f"--wrist-threshold is {wrist_threshold!r}; choose from {', '.join(THRESHOLD_RULES)}")
    profile = PROFILES[name]().with_wrist_kind(wrist_kind)
    if seeds is not None:
        profile = dataclasses.replace(profile, seeds=tuple(range(seeds)))
    return profile.with_wrist_threshold(wrist_threshold) if wrist_threshold is not None else profile


def _given_dataset(data: Path, torso: bool):
    """The dataset ``data``; refused where the torso band is asked for and it has none."""
    dataset = read_dataset(data)
    if torso and not dataset.has_torso:
        raise InputError(f"--torso: the dataset {data} has no torso band (two bands only); drop --torso, or give a "
                         "dataset recorded or simulated with the sternum band (imureach simulate --torso)")
    return dataset


def reproduce(profile_name: str, out: Path, data: Path | None = None, seeds: int | None = None,
              workers: int | None = None, force: bool = False, command: str = "",
              wrist_threshold: str | None = None, wrist_kind: str = "wrist", torso: bool = False) -> int:
    """Run (or reuse) every run of the study and write the report; returns the exit status.

    ``seeds``: repeat every run with seeds 0 .. seeds-1 (default: the profile's seeds);
    ``wrist_threshold``: the wrist curriculum's threshold rule (default: the profile's, the paper's 58 mm
    on ``full``; ``baseline`` scales it with the data, imureach.train.curriculum);
    ``wrist_kind``: the wrist model the target models and baselines stand on (the paper's MLP,
    ``wrist``, or ``armvec``); the armvec model on all sensors is trained and reported either way.
    ``torso``: simulate the campaign with the sternum band; a dataset ``data`` that has it is read
    with it whatever ``torso`` says (the armvec model is then trained with and without it).
    """
    profile = study_profile(profile_name, seeds, wrist_threshold, wrist_kind)
    check_into(out, REPORT, command="reproduce")  # never into a dataset, a checkpoint or another command's folder
    given = None if data is None else _given_dataset(data, torso)  # refused before anything is written
    cache = out / CACHE
    cache.mkdir(parents=True, exist_ok=True)
    if given is None:
        profile = profile.with_torso(torso)
        data_path = study_dataset(profile, cache)
        dataset = read_dataset(data_path)
    else:
        data_path, dataset = data, given
        profile = dataclasses.replace(profile, torso=dataset.has_torso)
    jobs = plan_jobs(profile)
    workers = workers or max(1, min(os.cpu_count() or 1, 2))
    bands = ", with the torso band" if profile.torso else ""
    print(f"reproduce: profile {profile_name}{bands}, seeds {list(profile.seeds)}, targets on {profile.wrist_kind}, "
          f"{len(jobs)} runs on {workers} "
          f"worker(s), dataset {data_path}")
    started = time.perf_counter()
    results = run_jobs(jobs, data_path, cache / "runs", profile, dataset.meta.content_hash, workers, force)
    index = write_report(results, profile, dataset.meta.board, out, command, dataset.meta.content_hash,
                         time.perf_counter() - started)
    failed = [r for r in results if r["status"] == "failed"]
    print(f"report: {index} ({time.perf_counter() - started:.0f} s; {len(results) - len(failed)} runs ok, "
          f"{len(failed)} failed)")
    for run in failed:
        print(f"  FAILED {run['name']}: {run.get('error')}")
    return 4 if failed else 0
