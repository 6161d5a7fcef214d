"""The cell-posterior model from the command line: trained, evaluated with its cells and regions,
and streamed: every message carries its distribution (imureach.prediction/2 on), whose point is the
message's target."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from imureach.cli import main
from imureach.data.dataset import read_dataset
from imureach.models.checkpoint import load_checkpoint
from imureach.models.posterior.mixture import least_expected_distance


def test_train_evaluate_and_stream_a_posterior_model(small_dataset_dir: Path, saved_wrist_dir: Path,
                                                     tmp_path: Path, capsys) -> None:
    out = tmp_path / "posterior"
    assert main(["train", "target", "--kind", "posterior", "--data", str(small_dataset_dir), "--wrist",
                 str(saved_wrist_dir), "--out", str(out), "--epochs", "1", "--hidden-size", "8", "--quiet"]) == 0
    checkpoint = load_checkpoint(out)
    assert checkpoint.kind == "posterior" and checkpoint.model.config.cells == 42
    assert checkpoint.metrics["wrist_inputs"]["mode"] == "in_sample"
    assert set(checkpoint.metrics["calibration"]) >= {"temperature", "sd_scale", "coverage_after"}
    capsys.readouterr()
    assert main(["evaluate", "--data", str(small_dataset_dir), "--model", str(out), "--out", str(tmp_path / "ev")]) == 0
    assert "50 % / 90 % regions hold" in capsys.readouterr().out
    scores = json.loads((tmp_path / "ev" / "results.json").read_text())[0]["posterior"]
    assert len(scores["cells"]["top1"]) == len(scores["cells"]["phase_pct"]) == 21
    sink = tmp_path / "messages.jsonl"
    assert main(["stream", "--source", f"replay:{small_dataset_dir}", "--model", str(out), "--onset", "none",
                 "--sink", f"jsonl:{sink}", "--count", "240"]) == 0
    messages = [json.loads(line) for line in sink.read_text().splitlines()]
    predictions = [m for m in messages if m["schema"] == "imureach.prediction/3" and m["target_m"] is not None]
    assert len(predictions) == 240
    board = read_dataset(small_dataset_dir).meta.board.cell_names()
    for message in predictions[::40]:
        distribution = message["target_distribution"]
        assert 1 <= len(distribution["cells"]) <= 8 and set(distribution["cells"]) <= set(board)
        assert distribution["p"] == sorted(distribution["p"], reverse=True) and sum(distribution["p"]) <= 1.0 + 1e-3
        assert len(message["target_sd_m"]) == 3 and min(message["target_sd_m"]) > 0
        if sum(distribution["p"]) > 0.999:  # the cells that travel hold the whole mass: the point is theirs
            point = least_expected_distance(torch.tensor(distribution["p"], dtype=torch.float64),
                                            torch.tensor(distribution["mean_m"], dtype=torch.float64))
            np.testing.assert_allclose(point.numpy(), message["target_m"], atol=2e-3)
