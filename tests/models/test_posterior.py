"""The cell-posterior target model: its mixture's point of least expected distance and regions
against their definitions, training with anchors and calibration, and the stream's distribution
equal to the batch one, on PyTorch and ONNX Runtime."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import optimize, stats

from imureach.data.board import Board
from imureach.data.dataset import Dataset
from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from imureach.models.export import export_onnx
from imureach.models.inference import step_inputs
from imureach.models.posterior import PosteriorModelConfig, predict_distribution
from imureach.models.posterior.mixture import covered, least_expected_distance, region_thresholds
from imureach.models.registry import predict
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.train.data import episode_arrays
from imureach.train.posterior import cell_anchors, cell_indices
from imureach.train.recurrent import RecurrentTrainConfig, train_recurrent

TINY = PosteriorModelConfig(hidden_size=8, layers=1, head_hidden=16)


@pytest.fixture(scope="module")
def tiny_posterior(written_dataset: Dataset, tiny_wrist: Checkpoint) -> Checkpoint:
    return train_recurrent(written_dataset, tiny_wrist, TINY, RecurrentTrainConfig(epochs=2, batch_size=16),
                           progress=False)


@pytest.mark.parametrize("changes, message", [
    ({"cells": 1}, "posterior model: cells must be a whole number from 2 to 676, got 1"),
    ({"offset_range_m": 0.0}, "posterior model: offset_range_m must be from 0.001 to 1.0 m, got 0.0"),
    ({"min_sd_m": float("nan")}, "posterior model: min_sd_m must be from 0.0001 to 0.5 m, got nan"),
    ({"layers": 4}, "recurrent model: layers must be a whole number from 1 to 3, got 4"),
])
def test_a_bad_config_is_refused_with_the_field_named(changes: dict, message: str) -> None:
    with pytest.raises(InputError) as error:
        PosteriorModelConfig(**changes)
    assert str(error.value) == message


def _expected_distance(point: np.ndarray, probs: np.ndarray, means: np.ndarray) -> float:
    return float((probs * np.linalg.norm(means - point, axis=-1)).sum())


def test_the_point_is_the_weighted_geometric_median_of_the_cells_means() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        probs = rng.dirichlet(np.full(42, 0.3))  # a spread posterior over the board's 42 cells
        means = rng.uniform(-0.3, 0.3, (42, 3))
        point = least_expected_distance(torch.tensor(probs), torch.tensor(means)).numpy()
        best = optimize.minimize(_expected_distance, point, (probs, means), method="Nelder-Mead",
                                 options={"xatol": 1e-7, "fatol": 1e-10, "maxiter": 5000}).fun
        assert _expected_distance(point, probs, means) <= best + 1e-3  # within 1 mm
    # a cell with more than half the mass: the point is on it (a weighted median)
    means = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.0, 0.3]])
    point = least_expected_distance(torch.tensor([0.6, 0.3, 0.1], dtype=torch.float64), torch.tensor(means))
    np.testing.assert_allclose(point.numpy(), means[0], atol=2e-3)


def test_a_single_gaussian_s_regions_are_its_chi_square_balls() -> None:
    sd = 0.02
    probs, means, sds = np.ones((1, 1)), np.zeros((1, 1, 3)), np.full((1, 1, 3), sd)
    thresholds = region_thresholds(probs, means, sds, (0.5, 0.9))[0]
    for level, threshold in zip((0.5, 0.9), thresholds):
        radius = sd * np.sqrt(stats.chi2.ppf(level, 3))
        at_radius = -1.5 * np.log(2 * np.pi * sd * sd) - 0.5 * (radius / sd) ** 2
        assert threshold == pytest.approx(at_radius, abs=0.25)  # 512 draws place the edge within ~5 % of r


def test_targets_drawn_from_the_mixture_fall_in_its_regions_as_often_as_the_level() -> None:
    rng = np.random.default_rng(1)
    n, cells = 1500, 5
    probs = rng.dirichlet(np.ones(cells), n)
    means = rng.uniform(-0.2, 0.2, (n, cells, 3))
    sds = rng.uniform(0.01, 0.05, (n, cells, 3))
    component = np.array([rng.choice(cells, p=p) for p in probs])
    targets = means[np.arange(n), component] + sds[np.arange(n), component] * rng.standard_normal((n, 3))
    inside = covered(targets, probs, means, sds, (0.5, 0.9))
    assert inside[:, 0].mean() == pytest.approx(0.5, abs=0.04)
    assert inside[:, 1].mean() == pytest.approx(0.9, abs=0.025)
    assert (inside[:, 0] <= inside[:, 1]).all()  # the 50 % region lies inside the 90 % one


def test_anchors_are_each_cell_s_mean_final_wrist_and_an_unvisited_cell_is_placed_like_the_others() -> None:
    board = Board()
    names = np.array(["A0", "A0", "B2"])
    cells = cell_indices(board, PosteriorModelConfig(), names)
    final = np.array([[0.0, -0.05, 0.0], [0.02, -0.03, 0.02], [0.1, -0.04, 0.1]])
    anchors = cell_anchors(board, cells, final)
    np.testing.assert_allclose(anchors[cells[0]], [0.01, -0.04, 0.01], atol=1e-7)
    np.testing.assert_allclose(anchors[cells[2]], final[2], atol=1e-7)
    shift = np.mean([anchors[cells[0]] - board.cell_centre("A0"), final[2] - board.cell_centre("B2")], axis=0)
    np.testing.assert_allclose(anchors[board.cell_names().index("G5")], board.cell_centre("G5") + shift, atol=1e-7)


def test_a_board_of_another_size_is_refused() -> None:
    with pytest.raises(InputError) as error:
        cell_indices(Board(columns=3, rows=2), PosteriorModelConfig(), np.array(["A0"]))
    assert str(error.value) == ("posterior model: the config has 42 cells, the dataset's board 6 (3 x 2); "
                                "set cells=6")


def test_training_calibrates_the_90_percent_regions_on_the_held_out_sessions(tiny_posterior: Checkpoint) -> None:
    report = tiny_posterior.metrics["calibration"]
    assert report["coverage_after"] == pytest.approx(0.9, abs=0.03)
    assert float(tiny_posterior.model.sd_scale) == pytest.approx(report["sd_scale"], abs=1e-4)
    assert report["sd_scale"] != 1.0 and report["coverage_before"] != report["coverage_after"]
    assert float(tiny_posterior.model.temperature) == pytest.approx(report["temperature"], abs=1e-4)
    assert tiny_posterior.kind == "posterior"


def test_the_stream_gives_the_batch_distribution_at_every_frame_on_both_runtimes(
        tiny_posterior: Checkpoint, written_dataset: Dataset, tmp_path) -> None:
    folder = save_checkpoint(tiny_posterior, tmp_path / "posterior")
    checkpoint = load_checkpoint(folder)
    export_onnx(checkpoint)
    test = episode_arrays(written_dataset, "test")
    imu = test.imu[:2]
    inputs = step_inputs(checkpoint.model.config, imu, predict(checkpoint.wrist, imu))
    probs, means, sds = predict_distribution(checkpoint.model, inputs)
    points = predict(checkpoint, imu)
    assert np.allclose(probs.sum(-1), 1.0, atol=1e-5)
    for runtime, tolerance in (("torch", 1e-6), ("onnx", 1e-4)):
        predictor = StreamingPredictor(checkpoint, PredictorConfig(runtime=runtime, onset="none", hold_after_s=None))
        for e in range(len(imu)):
            predictor.reset()
            for t, values in enumerate(imu[e]):
                made = predictor.step(ImuSample(values=values, received_s=0.0))
                got = made.distribution
                assert got.cells == tuple(written_dataset.meta.board.cell_names())
                np.testing.assert_allclose(got.probs, probs[e, t], atol=tolerance)
                np.testing.assert_allclose(got.means_m, means[e, t], atol=tolerance)
                np.testing.assert_allclose(got.sds_m, sds[e, t], atol=tolerance)
                np.testing.assert_allclose(made.target_m, points[e, t], atol=tolerance)


def test_evaluation_scores_the_cells_and_regions_as_read_at_each_reach_s_own_phase(
        tiny_posterior: Checkpoint, written_dataset: Dataset) -> None:
    from imureach.eval.evaluate import evaluate_checkpoint, motion_labels, results_table

    result = evaluate_checkpoint(tiny_posterior, written_dataset)
    scores = result.info["posterior"]
    test = episode_arrays(written_dataset, "test")
    config = tiny_posterior.model.config
    probs, means, sds = predict_distribution(tiny_posterior.model, step_inputs(
        config, test.imu, predict(tiny_posterior.wrist, test.imu)))
    onset, end = motion_labels(written_dataset, "test")
    truth = cell_indices(written_dataset.meta.board, config, test.target_cell)
    for pct in (25.0, 100.0):  # by hand: each episode's latest frame at its phase, the true cell's rank there
        frames = np.floor((onset + (end - onset) * pct / 100) * 60.0 + 1e-6).astype(int) - 1
        order = np.argsort(-probs[np.arange(len(frames)), frames], axis=-1)
        rank = np.argmax(order == truth[:, None], axis=-1)
        k = scores["cells"]["phase_pct"].index(pct)
        assert scores["cells"]["top1"][k] == pytest.approx((rank == 0).mean(), abs=1e-4)
        assert scores["cells"]["top3"][k] == pytest.approx((rank < 3).mean(), abs=1e-4)
    assert all(a <= b for a, b in zip(scores["cells"]["top1"], scores["cells"]["top3"]))
    fifty, ninety = scores["regions"]["pooled"]
    assert 0.0 <= fifty <= ninety <= 1.0
    assert "50 % / 90 % regions hold" in results_table([result])[-1]


def test_a_bad_point_weight_is_refused() -> None:
    with pytest.raises(InputError) as error:
        PosteriorModelConfig(point_weight=-1)
    assert str(error.value) == "posterior model: point_weight must be from 0 to 100, got -1"
