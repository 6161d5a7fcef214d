"""Evaluating a checkpoint and the baselines on one split, all on the same metric."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from imureach.data.board import Board
from imureach.data.dataset import Dataset
from imureach.eval.evaluate import (
    Evaluation,
    evaluate_baselines,
    evaluate_checkpoint,
    results_table,
    write_results,
)
from imureach.eval.metrics import errors_mm, summarize
from imureach.models.baselines import MeanTarget
from imureach.models.checkpoint import Checkpoint, CheckpointError
from imureach.models.inference import predict_wrist
from imureach.models.wrist import WristModelConfig
from imureach.train.curriculum import CurriculumConfig
from imureach.train.data import episode_arrays
from imureach.train.wrist import WristTrainConfig, train_wrist


@pytest.fixture(scope="module")
def wrist(small_dataset: Dataset) -> Checkpoint:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        torch.manual_seed(0)
        return train_wrist(small_dataset, WristModelConfig(hidden_sizes=(16,)),
                           WristTrainConfig(epochs=1, curriculum=CurriculumConfig(enabled=False)), progress=False)
    finally:
        torch.set_num_threads(threads)


def test_evaluate_wrist_checkpoint(wrist: Checkpoint, small_dataset: Dataset) -> None:
    test = episode_arrays(small_dataset, "test")
    result = evaluate_checkpoint(wrist, small_dataset, "test")
    expected = errors_mm(predict_wrist(wrist, test.imu), test.wrist)
    assert result.name == "mlp[all]" and result.kind == "wrist"
    assert result.summary.mean_mm == pytest.approx(expected.mean())
    assert result.summary.std_mm == pytest.approx(expected.mean(axis=1).std())
    assert result.summary.n_episodes == 42
    assert result.info["parameter_count"] == wrist.parameter_count


def test_evaluate_refuses_incompatible_data(wrist: Checkpoint, small_dataset: Dataset) -> None:
    other = Dataset(small_dataset.meta.replace(sample_rate_hz=100.0), small_dataset.table)
    with pytest.raises(CheckpointError, match=r"model was trained at 60 Hz, dataset split 'test' is sampled at 100 Hz"):
        evaluate_checkpoint(wrist, other, "test")


def test_baselines_share_the_metric(wrist: Checkpoint, small_dataset: Dataset, tmp_path: Path) -> None:
    results = evaluate_baselines(small_dataset, wrist, "test", window=60)
    assert [r.name for r in results] == ["mean_target", "min_jerk", "nearest_neighbour", "filter_fk"]
    assert [r.kind for r in results] == ["target", "target", "target", "wrist"]
    train, test = episode_arrays(small_dataset, "train"), episode_arrays(small_dataset, "test")
    mean_target = MeanTarget(60).fit(train.final_wrist).predict(np.zeros_like(test.wrist))
    expected = np.nanmean(errors_mm(mean_target, test.final_wrist))
    assert results[0].summary.mean_mm == pytest.approx(expected, rel=1e-6)
    assert results[0].summary.by_time_mean_mm[58] is None and results[0].summary.by_time_mean_mm[59] is not None
    assert results[3].summary.mean_mm < 250.0
    lines = results_table(results)
    assert len(lines) == 2 + len(results) and lines[2].startswith("mean_target")
    # a name longer than the column widens it for every row: the columns stay aligned
    long = dataclasses.replace(results[0], name="posterior[raw+positions:all] on armvec[all]")
    header, _, *rows = results_table([long, *results[1:]])
    assert {row.index(" target ") for row in rows[:3]} == {header.index(" kind ")} == {len(long.name)}
    written = json.loads(write_results(results, tmp_path / "out" / "results.json").read_text())
    assert [r["name"] for r in written] == [r.name for r in results]
    assert [Evaluation.from_dict(r).summary for r in written] == [r.summary for r in results]


def test_evaluations_follow_each_reachs_own_motion(wrist: Checkpoint, small_dataset: Dataset) -> None:
    mean_target, *_, filter_fk = evaluate_baselines(small_dataset, wrist, "test", window=60)
    onset, end = (small_dataset.frames((name,), "test")[:, 0, 0].astype(np.float64)
                  for name in ("onset_s", "motion_end_s"))
    # mean_target's error is one number per reach from its first prediction (frame 59, 1.0 s) on
    train, test = episode_arrays(small_dataset, "train"), episode_arrays(small_dataset, "test")
    per_reach = errors_mm(MeanTarget(60).fit(train.final_wrist).predict(np.zeros_like(test.wrist)),
                          test.final_wrist)[:, -1]
    at_half = onset + 0.5 * (end - onset)  # s
    predicted = np.floor(at_half * 60.0 + 1e-6) >= 60  # frame 59 or later is available
    summary = mean_target.summary
    assert summary.at_phase_mm(50.0) == pytest.approx(per_reach[predicted].mean())
    assert summary.by_phase_covered[10] == pytest.approx(predicted.mean())
    assert summary.by_phase_covered[0] == 0.0  # every onset is before 1.0 s: nothing predicted yet
    assert filter_fk.summary.by_phase_covered == [1.0] * 21  # a wrist estimator predicts every frame
    assert set(filter_fk.summary.earliest_phase_pct) == {"87.5", "60"}
    header, _, *rows = results_table([mean_target, filter_fk])
    assert header.split()[-4:] == ["p=25%", "p=50%", "p=75%", "stays<87.5mm"]
    # not every reach is predicted yet at 75 % (from 1.0 s): the share of reaches the mean is over
    assert rows[0].split()[-2] == f"{summary.at_phase_mm(75.0):.0f}({summary.by_phase_covered[15]:.0%})"
    assert summary.by_phase_covered[15] < 1.0
    wrist_cells = rows[1].split()[-4:-1]
    assert wrist_cells == [f"{filter_fk.summary.at_phase_mm(p):.1f}" for p in (25.0, 50.0, 75.0)]


def test_table_shows_the_earliest_good_time_or_never() -> None:
    rate, onset, end = 20.0, np.array([0.25, 0.5]), np.array([1.25, 2.5])
    frame_s = (np.arange(60) + 1) / rate
    phase = np.clip((frame_s[None, :] - onset[:, None]) / (end - onset)[:, None], 0.0, 1.0)
    falling = np.array([[200.0], [100.0]]) * (1.0 - phase)  # mean 150 (1 - p): below 87.5 mm from 45 %
    board, cells = Board(columns=3, rows=2), np.array(["A0", "B1"])
    rows = results_table([Evaluation(name, "wrist", summarize(e, cells, board, rate, onset_s=o, motion_end_s=end))
                          for name, e, o in (("falling", falling, onset), ("flat", np.full((2, 60), 100.0), onset),
                                             ("unlabelled", falling, None))])[2:]
    assert rows[0].split()[-4:] == ["112.5", "75.0", "37.5", "45%/0.55s"]
    assert rows[1].split()[-1] == "never"
    assert rows[2].split()[-4:] == ["-", "-", "-", "-"]
