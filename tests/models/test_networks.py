"""The learned models' contracts: physical units in and out, shapes, structure, config validation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from imureach.models.target import TargetLSTM, TargetModelConfig, assemble_inputs
from imureach.models.wrist import WristMLP, WristModelConfig


@pytest.fixture(autouse=True)
def _seeded():
    torch.manual_seed(0)


def test_wrist_mlp_normalises_inside_the_module() -> None:
    model = WristMLP(WristModelConfig(hidden_sizes=(8, 4)), 3).eval()
    in_mean, in_scale = np.array([1.0, -2.0, 50.0]), np.array([0.5, 2.0, 10.0])
    out_mean, out_scale = np.array([0.1, -0.3, 0.2]), np.array([0.05, 0.1, 0.02])
    model.set_normalization(in_mean, in_scale, out_mean, out_scale)
    x = torch.tensor([[1.5, 0.0, 40.0], [0.0, 1.0, 70.0]])
    z = (x - torch.tensor(in_mean, dtype=torch.float32)) / torch.tensor(in_scale, dtype=torch.float32)
    expected = model.net(z) * torch.tensor(out_scale, dtype=torch.float32) + torch.tensor(out_mean, dtype=torch.float32)
    torch.testing.assert_close(model.predict(x), expected)
    with torch.no_grad():
        model.net[-1].weight.zero_()
        model.net[-1].bias.zero_()
    torch.testing.assert_close(model.predict(x), torch.tensor(out_mean, dtype=torch.float32).expand(2, 3))
    # the statistics are buffers: they travel in the state dict
    assert {"input_mean", "input_scale", "output_mean", "output_scale"} <= set(model.state_dict())


def test_wrist_mlp_structure_and_loss() -> None:
    model = WristMLP(WristModelConfig(hidden_sizes=(8, 4), dropout=0.2), 6)
    linears = [m for m in model.net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(6, 8), (8, 4), (4, 3)]
    assert sum(isinstance(m, torch.nn.Dropout) for m in model.net) == 2
    batch = {"imu": torch.randn(5, 6), "wrist": torch.randn(5, 3)}
    model.eval()
    loss, info = model(batch)
    expected = 1000.0 * torch.linalg.vector_norm(model.predict(batch["imu"]) - batch["wrist"], dim=-1).mean()
    torch.testing.assert_close(loss, expected)
    assert info["error_mm"] == pytest.approx(float(expected.detach()))


def test_target_lstm_shapes_and_structure() -> None:
    config = TargetModelConfig(window=12, branches=3, rows=2, hidden_size=5, cnn_channels=4, head_hidden=7)
    model = TargetLSTM(config, 3).eval()
    assert len(model.rows) == 2 and all(len(row) == 3 for row in model.rows)
    assert model.rows[0][0].input_size == 3 and model.rows[1][0].input_size == 5
    assert model.head[0].in_features == 4 * 5
    windows = torch.randn(6, 12, 3)
    out = model.predict(windows)
    assert out.shape == (6, 3)
    # each window is predicted on its own: a batch gives what its items give one by one
    torch.testing.assert_close(torch.cat([model.predict(windows[i:i + 1]) for i in range(6)]), out)
    loss, info = model({"windows": windows, "target": torch.zeros(6, 3)})
    torch.testing.assert_close(loss, 1000.0 * torch.linalg.vector_norm(out, dim=-1).mean())


def test_target_lstm_output_in_metres_around_the_output_mean() -> None:
    model = TargetLSTM(TargetModelConfig(window=4, branches=2, rows=1, hidden_size=3), 3).eval()
    model.set_normalization(np.zeros(3), np.ones(3), np.array([0.1, -0.05, 0.2]), np.ones(3))
    with torch.no_grad():
        model.head[-1].weight.zero_()
        model.head[-1].bias.zero_()
    torch.testing.assert_close(model.predict(torch.randn(2, 4, 3)), torch.tensor([[0.1, -0.05, 0.2]] * 2))


def test_assemble_inputs_raw_then_positions() -> None:
    raw = np.full((2, 5, 4), 7.0)
    positions = np.full((2, 5, 3), -1.0)
    both = assemble_inputs(TargetModelConfig(input="raw+positions"), raw, positions)
    assert both.shape == (2, 5, 7) and both.dtype == np.float32
    assert (both[..., :4] == 7.0).all() and (both[..., 4:] == -1.0).all()
    assert assemble_inputs(TargetModelConfig(input="positions"), None, positions).shape == (2, 5, 3)
    assert assemble_inputs(TargetModelConfig(input="raw"), raw, None).shape == (2, 5, 4)


def test_target_config_names_and_inputs() -> None:
    assert TargetModelConfig(input="raw").name == "lstm"
    assert TargetModelConfig(input="positions").name == "lstm_pos"
    assert TargetModelConfig(input="raw+positions").name == "lstm_pos"
    assert TargetModelConfig(input="raw+positions").uses_raw and TargetModelConfig(input="raw+positions").uses_positions
    assert not TargetModelConfig(input="raw").uses_positions


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: TargetModelConfig(input="imu"),
         "target model: input must be one of ('positions', 'raw+positions', 'raw'), got 'imu'"),
        (lambda: TargetModelConfig(window=0), "target model: window must be a whole number from 1 to 600, got 0"),
        (lambda: TargetModelConfig(feature_set="x"), "target model: unknown feature_set 'x'; choose from"),
        (lambda: WristModelConfig(feature_set="x"), "wrist model: unknown feature_set 'x'; choose from"),
        (lambda: WristModelConfig(hidden_sizes=()), "wrist model: hidden_sizes must hold 1 to 8 layer widths, got 0"),
        (lambda: WristModelConfig(dropout=1.0), "wrist model: dropout must be in [0, 1), got 1.0"),
    ],
)
def test_config_validation_messages(build, message: str) -> None:
    with pytest.raises(ValueError) as error:
        build()
    assert str(error.value).startswith(message)


@pytest.mark.hostile("unbounded model config")
@pytest.mark.parametrize(
    ("build", "message"),
    [  # sizes that would take gigabytes or hours to build are refused, naming the bound
        (lambda: TargetModelConfig(window=10**9), "target model: window must be a whole number from 1 to 600, "
                                                  "got 1000000000"),
        (lambda: TargetModelConfig(branches=10**7), "target model: branches must be a whole number from 1 to 16, "
                                                    "got 10000000"),
        (lambda: TargetModelConfig(rows=5), "target model: rows must be a whole number from 1 to 4, got 5"),
        (lambda: TargetModelConfig(hidden_size=257), "target model: hidden_size must be a whole number from 1 to 256, "
                                                     "got 257"),
        (lambda: TargetModelConfig(cnn_channels=65), "target model: cnn_channels must be a whole number from 1 to 64, "
                                                     "got 65"),
        (lambda: TargetModelConfig(head_hidden=10**6), "target model: head_hidden must be a whole number from 1 to "
                                                       "256, got 1000000"),
        (lambda: TargetModelConfig(window=60.5), "target model: window must be a whole number from 1 to 600, got 60.5"),
        (lambda: TargetModelConfig(dropout=float("nan")), "target model: dropout must be in [0, 1), got nan"),
        (lambda: WristModelConfig(hidden_sizes=(512,) * 9), "wrist model: hidden_sizes must hold 1 to 8 layer widths, "
                                                            "got 9"),
        (lambda: WristModelConfig(hidden_sizes=(512, 10**7)), "wrist model: hidden_sizes must be whole widths from 1 "
                                                              "to 2048, got [512, 10000000]"),
        (lambda: WristModelConfig(hidden_sizes=(0,)), "wrist model: hidden_sizes must be whole widths from 1 to 2048, "
                                                      "got [0]"),
        (lambda: WristModelConfig(dropout=float("nan")), "wrist model: dropout must be in [0, 1), got nan"),
    ],
)
def test_sizes_are_bounded(build, message: str) -> None:
    with pytest.raises(ValueError) as error:
        build()
    assert str(error.value) == message


def test_the_largest_configs_build_within_memory() -> None:
    from imureach.models.target.config import SIZE_BOUNDS
    from imureach.models.wrist.config import MAX_LAYERS, MAX_WIDTH

    target = TargetLSTM(TargetModelConfig(input="raw+positions", **SIZE_BOUNDS), 21)
    wrist = WristMLP(WristModelConfig(hidden_sizes=(MAX_WIDTH,) * MAX_LAYERS), 18)
    for model in (target, wrist):
        assert sum(p.numel() for p in model.parameters()) < 40_000_000  # under 160 MB of float32
