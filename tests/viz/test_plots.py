"""Each subject's figures, drawn from small results made here: a PNG of the size its layout
asks for at viz's one resolution (figure inches x DPI)."""

from __future__ import annotations

import numpy as np
import pytest

from imureach.data.board import Board
from imureach.eval.evaluate import Evaluation
from imureach.eval.metrics import summarize
from imureach.robot.study import StudyConfig, Trial
from imureach.viz.dataset import plot_coverage, plot_episode
from imureach.viz.evaluation import plot_error_over_time, plot_error_vs_window, plot_heatmaps
from imureach.viz.figure import DPI, plt
from imureach.viz.robot import plot_distributions
from imureach.viz.tuning import Curve, optuna_style, plot_curriculum, plot_note
from tests.viz.test_figure import png_size

RATE_HZ = 60.0


def _evaluation(name: str, window: int, rng: np.random.Generator, board: Board) -> Evaluation:
    errors = rng.uniform(20, 200, size=(board.n_cells, 120))  # (E, T) mm, one episode per cell
    errors[:, : window - 1] = np.nan  # no prediction before a full window
    summary = summarize(errors, np.array(board.cell_names()), board, RATE_HZ)
    return Evaluation(name, "target", summary, {"window": window})


def _trial(robot: str, final_mm: float, wait_s: float | None) -> Trial:
    path = np.zeros((60, 3))
    return Trial("p1", 0, robot, "A0", 1.2, 0.1, wait_s is not None, wait_s, final_mm, final_mm / 2, None,
                 np.zeros((60, 7)), path, path, path)


def test_dataset_figures(small_dataset, tmp_path) -> None:
    assert png_size(plot_episode(small_dataset, 3, tmp_path / "episode.png")) == (15 * DPI, 8 * DPI)
    splits = len(small_dataset.meta.splits)
    assert png_size(plot_coverage(small_dataset, tmp_path / "coverage.png")) == (6 * splits * DPI, 5 * DPI)


def test_evaluation_figures(tmp_path) -> None:
    rng, board = np.random.default_rng(0), Board()
    results = [_evaluation(f"lstm_pos H={w}", w, rng, board) for w in (20, 40, 60)]
    over_time = plot_error_over_time(results, RATE_HZ, tmp_path / "time.png")
    assert png_size(over_time) == (8 * DPI, round(4.5 * DPI))
    assert png_size(plot_error_vs_window(results, tmp_path / "window.png")) == (6 * DPI, 4 * DPI)
    times = len(results[0].summary.heatmaps_mm)
    assert png_size(plot_heatmaps(results[0], board, tmp_path / "cells.png")) == (round(4.2 * times * DPI),
                                                                                    round(3.8 * DPI))


def test_rendezvous_distributions(tmp_path) -> None:
    trials = [_trial("predictive", 30.0, 0.2), _trial("reactive", 120.0, None), _trial("reactive", 50.0, 0.6)]
    figure = plot_distributions(trials, StudyConfig(), tmp_path / "d.png")
    assert png_size(figure) == (10 * DPI, round(3.8 * DPI))


def test_tuning_figures_keep_optuna_style_inside(tmp_path) -> None:
    curves = [Curve(0, False, (0, 1, 2), (0.5, 1.0, 1.0), (0.0, 80.0, 70.0)),
              Curve(1, True, (0,), (0.3,), (0.0,))]
    before = plt.rcParams["axes.facecolor"]
    with optuna_style():
        width, height = png_size(plot_curriculum(curves, "s", tmp_path / "curriculum.png"))
        note = png_size(plot_note("nothing yet", "history", tmp_path / "note.png"))
    assert plt.rcParams["axes.facecolor"] == before
    assert 0.8 * 7 * DPI < width <= 7 * DPI and 0.8 * 6 * DPI < height <= 6 * DPI  # cropped to what is drawn
    assert note[0] <= 6.4 * DPI and note[1] <= 4.8 * DPI


@pytest.mark.parametrize("episode", [-1, 10_000])
def test_an_unknown_episode_names_the_range(small_dataset, tmp_path, episode: int) -> None:
    message = rf"episode {episode} not in dataset \(episode_index runs 0\.\.125\)"
    with pytest.raises(ValueError, match=message):
        plot_episode(small_dataset, episode, tmp_path / "x.png")
