"""``imureach reproduce`` with the third band: the plan, the jobs that read the torso, the report's
rows and finding, and a two-band dataset refused where the torso is asked for."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imureach.cli import main
from imureach.data.dataset import write_dataset
from imureach.errors import InputError
from imureach.models.checkpoint import load_checkpoint
from imureach.sim.config import TorsoConfig
from imureach.sim.simulator import simulate_dataset
from imureach.study.jobs import Job, plan_jobs, run_job
from imureach.study.profiles import quick
from imureach.study.report import Results, write_report
from imureach.study.reproduce import reproduce, study_profile
from tests.conftest import small_config


@pytest.fixture(scope="module")
def torso_dataset_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("torso") / "dataset"
    write_dataset(simulate_dataset(small_config(torso=TorsoConfig(enabled=True))), path)
    return path


def test_with_the_torso_the_plan_adds_a_torso_armvec_model_that_the_targets_on_armvec_stand_on() -> None:
    two_band = plan_jobs(study_profile("quick", wrist_kind="armvec"))
    profile = study_profile("quick", wrist_kind="armvec").with_torso()
    assert profile.simulator.torso.enabled and not quick().simulator.torso.enabled
    jobs = plan_jobs(profile)
    assert [j for j in jobs if j.kind == "wrist"] == [j for j in two_band if j.kind == "wrist"]  # Table 1
    assert Job("armvec", 0, "all") in jobs and Job("armvec", 0, "all", torso=True) in jobs
    dependent = [j for j in jobs if j.wrist_dependency is not None]
    assert dependent and all(j.torso and j.wrist_dependency.torso and j.wrist_dependency in jobs for j in dependent)
    raw = Job("target", 0, "gyro", input="raw")
    assert raw in jobs and not raw.torso  # the plain LSTM reads no wrist model, so no torso
    # on the paper's MLP the targets read no torso; the torso armvec row is there beside the other
    on_mlp = plan_jobs(quick().with_torso())
    assert not any(j.torso for j in on_mlp if j.kind != "armvec")
    assert [j for j in on_mlp if j.torso] == [Job("armvec", s, "all", torso=True) for s in quick().seeds]
    # two-band jobs keep their records and keys; a torso job differs
    assert Job("armvec", 0).record() == {"kind": "armvec", "seed": 0, "feature_set": "all", "curriculum": True,
                                         "input": "positions", "window": 60}
    assert Job("armvec", 0).key("sha256:a", quick()) != Job("armvec", 0, torso=True).key("sha256:a", quick())
    assert Job("armvec", 0, torso=True).name == "armvec all+torso seed 0"
    with pytest.raises(ValueError, match="reads the torso band only through an armvec wrist model"):
        Job("target", 0, torso=True)


def test_a_two_band_dataset_asked_for_the_torso_is_refused(small_dataset_dir: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(InputError, match=r"--torso: the dataset .* has no torso band \(two bands only\); drop --torso"):
        reproduce("tiny", tmp_path / "report", data=small_dataset_dir, torso=True)
    out = tmp_path / "cli"
    assert main(["reproduce", "--profile", "tiny", "--data", str(small_dataset_dir), "--torso", "--out",
                 str(out)]) == 2
    assert "has no torso band (two bands only); drop --torso" in capsys.readouterr().err
    assert not out.exists()  # nothing written


def test_the_torso_jobs_read_the_band_and_the_report_sets_them_beside_the_two_band_ones(
        torso_dataset_dir: Path, tmp_path: Path) -> None:
    from imureach.data.dataset import read_dataset

    profile = study_profile("tiny", wrist_kind="armvec").with_torso()
    cache = tmp_path / "runs"
    armvec, torso = Job("armvec", 0, "all"), Job("armvec", 0, "all", torso=True)
    baselines = Job("baselines", 0, window=profile.window, wrist="armvec", torso=True)
    results = [run_job(job, str(torso_dataset_dir), str(cache), profile) for job in (armvec, torso, baselines)]
    assert [r["status"] for r in results] == ["complete"] * 3, [r.get("error") for r in results]
    data_hash = read_dataset(torso_dataset_dir).meta.content_hash
    model = load_checkpoint(cache / torso.key(data_hash, profile) / "model")
    assert model.model.config.torso_inputs
    assert not load_checkpoint(cache / armvec.key(data_hash, profile) / "model").model.config.torso_inputs
    # the baselines stand on the torso model: their wrist error is that model's
    evaluated = {e["name"]: e for e in results[2]["evaluations"]}
    assert evaluated and all(np.isfinite(e["mean_mm"]) for e in evaluated.values())
    lookup = Results(results, "armvec", torso=True)
    assert lookup.baselines() and lookup.runs(kind="baselines") == [results[2]]
    assert Results(results, "armvec").runs(kind="baselines") == []  # two-band lookups never see torso runs

    write_report(results, profile, read_dataset(torso_dataset_dir).meta.board, tmp_path / "report", "test",
                 data_hash)
    report = json.loads((tmp_path / "report" / "results.json").read_text())
    extra = next(rows for title, rows in report["tables"].items() if title.startswith("The armvec wrist model"))
    names = [row[0] for row in extra[1:]]
    assert names[:2] == ["armvec[all]", "armvec[all+torso]"]
    torso_row = dict(zip(extra[0], extra[2]))
    assert torso_row["shoulder"] == f"{results[1]['evaluations'][0]['shoulder_mm']:.1f}"
    gain = results[1]["evaluations"][0]["mean_mm"] - results[0]["evaluations"][0]["mean_mm"]
    finding = next(n for n in report["findings"] if n.startswith("The armvec wrist model (all sensors) reading"))
    assert f"{gain:+.1f} mm (one seed, so no interval)" in finding
    assert report["torso"] is True and "reading the sternum band" in (tmp_path / "report" / "report.md").read_text()
