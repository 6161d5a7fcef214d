"""One run of the study: train a model (or fit the baselines), evaluate it, keep the result.

Each job's folder in the cache is named by a hash of what determines its result (the dataset's
content hash, the job, the training config, the wrist model it stands on and the imureach version),
so a repeated study reuses finished runs and recomputes exactly those whose inputs changed.

Two wrist models: the paper's MLP (job kind "wrist", both regimes) and the armvec model (kind
"armvec": the arm vector and the shoulder apart, trained as imureach.train.default_models'
``best_wrist_training`` says). A target or baselines job's ``wrist`` names which one it stands on.
On a dataset with the sternum band an armvec job's ``torso`` reads it (the shoulder head's torso
inputs), and a target or baselines job's ``torso`` stands on that armvec model.
"""

from __future__ import annotations

import hashlib
import json
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import imureach
from imureach.config import to_dict
from imureach.errors import InputError
from imureach.study.profiles import StudyProfile
from imureach.train.default_models import WRIST_KINDS

RESULT_FILE = "result.json"
WRIST_JOBS = WRIST_KINDS  # the job kinds that train a wrist model; the values of Job.wrist


@dataclass(frozen=True)
class Job:
    kind: str  # "wrist" (the paper's MLP) | "armvec" | "target" | "baselines"
    seed: int
    feature_set: str = "all"
    curriculum: bool = True
    input: str = "positions"  # target jobs
    window: int = 60
    wrist: str = "wrist"  # the wrist model a target or baselines job stands on: "wrist" or "armvec"
    torso: bool = False  # an armvec model reading the sternum band (armvec jobs, and jobs on one)

    def __post_init__(self) -> None:
        if self.wrist not in WRIST_JOBS:
            raise InputError(f"wrist kind {self.wrist!r}; choose from {', '.join(WRIST_JOBS)}")
        if self.wrist != "wrist" and not self.stands_on_a_wrist:
            raise InputError(f"a {self.kind} job with input {self.input!r} uses no wrist model; leave wrist 'wrist'")
        if self.torso and self.kind != "armvec" and self.wrist != "armvec":
            raise InputError(f"a {self.kind} job reads the torso band only through an armvec wrist model; "
                             "set wrist 'armvec' or leave torso false")

    @property
    def stands_on_a_wrist(self) -> bool:
        return self.kind == "baselines" or (self.kind == "target" and self.input != "raw")

    def record(self) -> dict:
        """The job as stored and hashed: ``wrist`` only where not the paper's MLP and ``torso`` only
        where true, so the jobs keep the keys and records they had before either existed."""
        return {k: v for k, v in self.__dict__.items()
                if not (k == "wrist" and v == "wrist") and not (k == "torso" and not v)}

    @property
    def name(self) -> str:
        torso = "+torso" if self.torso else ""
        on = "" if self.wrist == "wrist" else f" on {self.wrist}{torso}"
        if self.kind == "wrist":
            return f"wrist {self.feature_set} {'curriculum' if self.curriculum else 'direct'} seed {self.seed}"
        if self.kind == "armvec":
            return f"armvec {self.feature_set}{torso} seed {self.seed}"
        if self.kind == "target":
            return f"target {self.input}:{self.feature_set} H={self.window}{on} seed {self.seed}"
        return f"baselines{on} seed {self.seed}"

    @property
    def wrist_dependency(self) -> "Job | None":
        """The wrist model a target or baseline job uses (of kind ``wrist``; the paper's MLP
        curriculum-trained; the same feature set as a raw+positions target, else all sensors)."""
        if not self.stands_on_a_wrist:
            return None
        features = self.feature_set if self.kind == "target" and self.input == "raw+positions" else "all"
        return Job(self.wrist, self.seed, features, True, torso=self.torso)

    def key(self, data_hash: str, profile: StudyProfile) -> str:
        payload = {"job": self.record(), "data": data_hash, "train": to_dict(self.training(profile)),
                   "version": imureach.__version__}
        if self.wrist_dependency is not None:
            payload["wrist"] = self.wrist_dependency.key(data_hash, profile)
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]

    def training(self, profile: StudyProfile):
        """The training config that determines this job's result (with its wrist model's key beside)."""
        from imureach.train.default_models import best_wrist_training

        if self.kind == "armvec":
            return best_wrist_training(profile.training.wrist, mount_frame=reads_mount_frame(self.feature_set))
        return profile.training.wrist if self.kind == "wrist" else profile.training.target


def plan_jobs(profile: StudyProfile, seeds: list[int] | None = None) -> list[Job]:
    """Every run of the study, for each seed (the profile's seeds unless given): the paper's runs
    with the targets on ``profile.wrist_kind``, and the armvec model on all sensors whatever it is
    (Table 1's armvec row; with the sternum band, ``profile.torso``, beside it the armvec model
    reading it, which the targets on armvec stand on), with any other armvec model a target stands on."""
    jobs: list[Job] = []
    for seed in profile.seeds if seeds is None else seeds:
        jobs += _seed_jobs(profile, seed)
    return jobs


def _seed_jobs(profile: StudyProfile, seed: int) -> list[Job]:
    on = profile.wrist_kind
    torso = profile.torso and on == "armvec"  # the targets on armvec stand on the one reading the torso
    jobs: list[Job] = []
    for features in profile.feature_sets:
        jobs += [Job("wrist", seed, features, True), Job("wrist", seed, features, False)]
    for features in profile.feature_sets:
        jobs += [Job("target", seed, features, input="raw", window=profile.window),
                 Job("target", seed, features, input="raw+positions", window=profile.window, wrist=on,
                     torso=torso)]
    for window in sorted(set(profile.windows) | {profile.window}):
        jobs.append(Job("target", seed, "all", input="positions", window=window, wrist=on, torso=torso))
    jobs.append(Job("baselines", seed, window=profile.window, wrist=on, torso=torso))
    armvec = [Job("armvec", seed, "all")] + ([Job("armvec", seed, "all", torso=True)] if profile.torso else [])
    armvec += [j.wrist_dependency for j in jobs if j.wrist == "armvec"]
    return jobs + list(dict.fromkeys(d for d in armvec if d is not None))


def run_job(job: Job, data_path: str, cache: str, profile: StudyProfile) -> dict[str, Any]:
    """Train and evaluate in this process; returns the result (also written to the job's folder)."""
    from imureach.data.dataset import read_dataset
    from imureach.eval.evaluate import evaluate_baselines, evaluate_checkpoint
    from imureach.models.checkpoint import load_checkpoint, save_checkpoint
    from imureach.models.target import TargetModelConfig
    from imureach.train.target import train_target

    start = time.perf_counter()
    dataset = read_dataset(data_path)
    folder = Path(cache) / job.key(dataset.meta.content_hash, profile)
    try:
        wrist = None
        if job.wrist_dependency is not None:  # its folder is keyed as the runner keyed it: before the seed is set
            key = job.wrist_dependency.key(dataset.meta.content_hash, profile)
            wrist = load_checkpoint(Path(cache) / key / "model")
        profile = profile.with_seed(job.seed)
        if job.kind == "wrist":
            return _finish(folder, job, _run_wrist(job, dataset, folder, profile), start)
        if job.kind == "armvec":
            return _finish(folder, job, _run_armvec(job, dataset, folder, profile), start)
        if job.kind == "target":
            model_config = TargetModelConfig(input=job.input, feature_set=job.feature_set, window=job.window)
            checkpoint = train_target(dataset, wrist, model_config, profile.training.target, progress=False)
        else:
            evaluations = evaluate_baselines(dataset, wrist, window=job.window)
            result = {"status": "complete", "evaluations": [e.to_dict() for e in evaluations]}
            return _finish(folder, job, result, start)
        save_checkpoint(checkpoint, folder / "model")
        evaluation = evaluate_checkpoint(checkpoint, dataset)
        result = {"status": checkpoint.metrics["status"], "evaluations": [evaluation.to_dict()],
                  "parameter_count": checkpoint.parameter_count, "epochs": len(checkpoint.history)}
    except Exception as error:  # recorded in the report and the exit status, never skipped silently
        result = {"status": "failed", "error": f"{type(error).__name__}: {error}", "traceback": traceback.format_exc()}
    return _finish(folder, job, result, start)


def _run_wrist(job: Job, dataset, folder: Path, profile: StudyProfile) -> dict[str, Any]:
    """One training run, evaluated under every epoch-selection rule (the configured rule's model
    is kept, for the target runs); an epoch kept by two rules is evaluated once."""
    from imureach.eval.evaluate import evaluate_checkpoint
    from imureach.models.checkpoint import save_checkpoint
    from imureach.models.wrist import WristModelConfig
    from imureach.train.wrist import train_wrist_selections

    config = profile.training.wrist if job.curriculum else profile.training.wrist.without_curriculum()
    checkpoints = train_wrist_selections(dataset, WristModelConfig(feature_set=job.feature_set), config,
                                         progress=False)
    checkpoint = checkpoints[config.selection]
    save_checkpoint(checkpoint, folder / "model")
    kept = checkpoint.metrics["selections"]
    by_epoch: dict[Any, dict[str, Any]] = {}
    for rule, candidate in checkpoints.items():
        if kept[rule]["epoch"] not in by_epoch:
            by_epoch[kept[rule]["epoch"]] = evaluate_checkpoint(candidate, dataset).to_dict()
    selections = {rule: {**kept[rule], "evaluation": by_epoch[kept[rule]["epoch"]]} for rule in checkpoints}
    return {"status": checkpoint.metrics["status"], "evaluations": [selections[config.selection]["evaluation"]],
            "selection": config.selection, "selections": selections,
            "parameter_count": checkpoint.parameter_count, "epochs": len(checkpoint.history)}


def reads_mount_frame(feature_set: str) -> bool:
    """Whether the study's armvec model on ``feature_set`` reads the bands in the mount's frames: the
    best model's choice, where every channel is there to fit the mount from."""
    from imureach.train.default_models import BEST_MOUNT_FRAME

    return BEST_MOUNT_FRAME and feature_set == "all"


def _run_armvec(job: Job, dataset, folder: Path, profile: StudyProfile) -> dict[str, Any]:
    """The armvec model on the job's feature set (reading the sternum band for a ``torso`` job; in the
    mount's frames on all channels), trained as ``best_wrist_training`` says (the profile's wrist
    curriculum, the epoch of lowest held-out error, mounting augmentation where it reads the bands as
    they come)."""
    from imureach.eval.evaluate import evaluate_checkpoint
    from imureach.models.armvec import ArmVecModelConfig
    from imureach.models.checkpoint import save_checkpoint
    from imureach.train.armvec import train_armvec

    config = ArmVecModelConfig(feature_set=job.feature_set, torso_inputs=job.torso,
                               mount_frame=reads_mount_frame(job.feature_set))
    checkpoint = train_armvec(dataset, config, job.training(profile), progress=False)
    save_checkpoint(checkpoint, folder / "model")
    return {"status": checkpoint.metrics["status"], "evaluations": [evaluate_checkpoint(checkpoint, dataset).to_dict()],
            "parameter_count": checkpoint.parameter_count, "epochs": len(checkpoint.history)}


def _finish(folder: Path, job: Job, result: dict[str, Any], start: float) -> dict[str, Any]:
    result.update({"job": job.record(), "name": job.name, "seconds": time.perf_counter() - start})
    folder.mkdir(parents=True, exist_ok=True)
    staging = folder / (RESULT_FILE + ".tmp")
    staging.write_text(json.dumps(result, indent=1))
    staging.replace(folder / RESULT_FILE)
    return result


def cached_result(job: Job, data_hash: str, cache: Path, profile: StudyProfile) -> dict[str, Any] | None:
    path = cache / job.key(data_hash, profile) / RESULT_FILE
    if not path.exists():
        return None
    result = json.loads(path.read_text())
    return None if result.get("status") == "failed" else result  # failures are retried
