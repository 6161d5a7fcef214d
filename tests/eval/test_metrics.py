"""Error metrics and summaries on hand-made numbers."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from imureach.data.board import Board
from imureach.eval.metrics import (
    PAPER_TIMES_S,
    cell_means,
    errors_mm,
    frame_at,
    summarize,
)


def test_errors_mm_per_frame() -> None:
    predicted = np.array([[[0.0, 0.0, 0.0], [0.003, 0.004, 0.0], [1.0, 1.0, 1.0]]], dtype=np.float32)
    truth = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 2.0]]])
    np.testing.assert_allclose(errors_mm(predicted, truth), [[0.0, 5.0, 1000.0]], rtol=1e-6)


def test_errors_mm_against_a_final_position() -> None:
    predicted = np.array([[[0.0, 0.0, 0.0], [0.0, 0.0, 0.012]], [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    final = np.array([[0.0, 0.0, 0.012], [1.0, 0.0, 0.0]])  # (E, 3): compared with every frame
    np.testing.assert_allclose(errors_mm(predicted, final), [[12.0, 0.0], [0.0, 0.0]], atol=1e-9)


def test_errors_mm_keeps_nan_where_no_prediction() -> None:
    predicted = np.array([[[np.nan] * 3, [0.0, 0.0, 0.001]]])
    result = errors_mm(predicted, np.zeros((1, 3)))
    assert np.isnan(result[0, 0]) and result[0, 1] == pytest.approx(1.0)


def test_frame_at_the_papers_times() -> None:
    assert frame_at(1.0, 60.0, 120) == 59
    assert frame_at(2.0, 60.0, 120) == 119
    assert frame_at(1.33, 60.0, 120) == 79  # round(79.8) - 1
    assert frame_at(1.65, 60.0, 120) == 98
    assert frame_at(0.0, 60.0, 120) == 0  # clipped into the episode
    assert frame_at(5.0, 60.0, 120) == 119
    assert frame_at(1.0, 100.0, 120) == 99
    assert PAPER_TIMES_S == (1.0, 1.33, 1.65, 2.0)


BOARD = Board(columns=3, rows=2)


def test_cell_means_grid_orientation() -> None:
    values = np.array([1.0, 5.0, 7.0, np.nan, 2.0, np.nan])
    cells = np.array(["A0", "C1", "C1", "B0", "B1", "A0"])
    grid = cell_means(values, cells, BOARD)
    assert len(grid) == BOARD.rows and all(len(row) == BOARD.columns for row in grid)
    assert grid == [
        [1.0, None, None],  # row 0: A0 = 1 (the NaN ignored), B0 only NaN, C0 never visited
        [None, 2.0, 6.0],  # row 1: A1 never visited, B1 = 2, C1 = mean(5, 7)
    ]


def test_cell_means_on_a_tall_board() -> None:
    grid = cell_means(np.array([3.0, 4.0]), np.array(["A4", "B0"]), Board(columns=2, rows=5))
    assert grid[4][0] == 3.0 and grid[0][1] == 4.0
    assert sum(v is not None for row in grid for v in row) == 2


def hand_made():
    nan = np.nan
    errors = np.array([
        [nan, 1.0, 2.0, 3.0],
        [nan, nan, 10.0, 20.0],
        [nan, nan, nan, nan],  # an episode with no prediction at all
    ])
    return errors, np.array(["A0", "C1", "B1"])


def test_summarize_conventions() -> None:
    errors, cells = hand_made()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # all-NaN frames must not warn
        summary = summarize(errors, cells, BOARD, sample_rate_hz=2.0, times_s=(1.0, 2.0))
    assert summary.mean_mm == pytest.approx((1 + 2 + 3 + 10 + 20) / 5)  # over every valid entry
    assert summary.std_mm == pytest.approx(np.std([2.0, 15.0]))  # across per-episode means: 6.5
    assert summary.std_mm == pytest.approx(6.5)
    assert summary.n_episodes == 3
    assert summary.by_time_mean_mm == [None, 1.0, 6.0, 11.5]
    assert summary.by_time_std_mm == [None, 0.0, 4.0, 8.5]
    # at 2 Hz, 1.0 s is frame 1 and 2.0 s frame 3
    assert summary.at_times_mm == {"1": 1.0, "2": 11.5}
    assert summary.heatmaps_mm["1"] == [[1.0, None, None], [None, None, None]]
    assert summary.heatmaps_mm["2"] == [[3.0, None, None], [None, None, 20.0]]
    json.dumps(summary.to_dict())  # None, not NaN, where nothing is predicted


def test_summarize_time_with_no_prediction_is_nan() -> None:
    errors, cells = hand_made()
    summary = summarize(errors, cells, BOARD, sample_rate_hz=2.0, times_s=(0.5,))
    assert np.isnan(summary.at_times_mm["0.5"])
    assert summary.heatmaps_mm["0.5"] == [[None, None, None], [None, None, None]]


def test_summarize_default_times_on_full_episodes() -> None:
    rng = np.random.default_rng(0)
    errors = rng.uniform(0, 100, (6, 120))
    cells = np.array(["A0", "A0", "B1", "C0", "C1", "B0"])
    summary = summarize(errors, cells, BOARD, sample_rate_hz=60.0)
    assert set(summary.at_times_mm) == {"1", "1.33", "1.65", "2"}
    assert summary.at_times_mm["1"] == pytest.approx(errors[:, 59].mean())
    assert summary.at_times_mm["2"] == pytest.approx(errors[:, 119].mean())
    assert summary.heatmaps_mm["2"][0][0] == pytest.approx(errors[:2, 119].mean())
    assert summary.mean_mm == pytest.approx(errors.mean())
    assert summary.std_mm == pytest.approx(errors.mean(axis=1).std())
    assert len(summary.by_time_mean_mm) == 120
