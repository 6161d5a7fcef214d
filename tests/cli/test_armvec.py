"""`imureach train wrist --kind armvec`, `evaluate` and `stream --shoulder`, as a user runs them."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imureach.cli import main
from imureach.data.dataset import read_dataset
from imureach.models.checkpoint import load_checkpoint
from imureach.models.inference import predict_separated
from imureach.train.data import episode_arrays

TRAIN = ["--hidden", "8", "--epochs", "1", "--no-curriculum", "--quiet"]


def test_train_evaluate_and_stream_an_armvec_model_with_a_given_shoulder(
        small_dataset_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    model = tmp_path / "armvec"
    data = str(small_dataset_dir)
    train = ["train", "wrist", "--kind", "armvec", "--data", data, "--out", str(model), *TRAIN]
    assert main(train) == 0
    assert load_checkpoint(model).kind == "armvec"
    capsys.readouterr()
    assert main(train) == 2
    assert "already exists (an armvec wrist checkpoint); choose another folder" in capsys.readouterr().err

    evaluation = ["evaluate", "--data", data, "--model", str(model), "--out", str(tmp_path / "e")]
    assert main(evaluation) == 0
    assert "arm vector" in capsys.readouterr().out
    (result,) = json.loads((tmp_path / "e" / "results.json").read_text())
    assert result["name"] == "armvec[all]" and result["arm_vector_mm"] > 0
    assert result["wrist_true_shoulder_mm"] == pytest.approx(result["arm_vector_mm"], rel=1e-5)

    out = tmp_path / "predictions.jsonl"
    assert main(["stream", "--source", f"replay:{data}", "--model", str(model), "--onset", "none",
                 "--shoulder", "0.05,-0.5,0.42", "--sink", f"jsonl:{out}"]) == 0
    assert "shoulder at 0.050, -0.500, 0.420 m (given)" in capsys.readouterr().err
    imu = episode_arrays(read_dataset(small_dataset_dir), "test").imu
    batch, _ = predict_separated(load_checkpoint(model), imu, np.array([0.05, -0.5, 0.42]))
    streamed = np.array([json.loads(line)["wrist_m"] for line in out.read_text().splitlines()])
    np.testing.assert_allclose(streamed, batch.reshape(-1, 3), atol=2e-6)  # 6-decimal JSON

    assert main(["stream", "--source", f"replay:{small_dataset_dir}", "--model", str(model),
                 "--shoulder", "0.05,-0.5"]) == 2
    assert ("--shoulder 0.05,-0.5: expected three coordinates in m, x,y,z in the board frame, e.g. "
            "0.1,-0.45,0.35") in capsys.readouterr().err
