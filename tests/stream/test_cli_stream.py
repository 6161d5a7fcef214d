"""`imureach export`, `imureach stream` and their errors, as a user runs them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from imureach.cli import main
from imureach.data.dataset import read_dataset
from imureach.models.checkpoint import load_checkpoint
from imureach.models.inference import predict_targets
from imureach.train.data import episode_arrays


@pytest.fixture()
def target_copy(saved_target_dir: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(saved_target_dir, tmp_path / "target"))


def test_export_then_replay_with_onnx_equals_batch(target_copy: Path, small_dataset_dir: Path, tmp_path: Path,
                                                   capsys: pytest.CaptureFixture) -> None:
    assert main(["export", str(target_copy)]) == 0
    assert "model.onnx" in capsys.readouterr().out
    out = tmp_path / "predictions.jsonl"
    assert main(["stream", "--source", f"replay:{small_dataset_dir}", "--model", str(target_copy), "--runtime", "onnx",
                 "--onset", "none", "--sink", f"jsonl:{out}"]) == 0
    assert "predictions" in capsys.readouterr().err
    messages = [json.loads(line) for line in out.read_text().splitlines()]
    imu = episode_arrays(read_dataset(small_dataset_dir), "test").imu
    assert len(messages) == imu.shape[0] * imu.shape[1]
    batch = predict_targets(load_checkpoint(target_copy), imu).reshape(-1, 3)
    streamed = np.array([m["target_m"] if m["target_m"] is not None else [np.nan] * 3 for m in messages])
    np.testing.assert_allclose(streamed, batch, atol=2e-5)  # ONNX Runtime vs PyTorch, and 6-decimal JSON


def test_stream_errors_name_the_fix(target_copy: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["stream", "--source", "usb", "--model", str(target_copy)]) == 2
    assert "use serial:PORT (e.g. serial:/dev/ttyACM0) or replay:DATASET_FOLDER" in capsys.readouterr().err
    assert main(["stream", "--source", "replay:x", "--model", str(target_copy), "--runtime", "onnx"]) == 2
    assert f"export the model first with `imureach export {target_copy}`" in capsys.readouterr().err
    assert main(["stream", "--source", "serial:/dev/null", "--model", str(target_copy), "--protocol", "legacy",
                 "--legacy-units", "rpm,g,uT"]) == 2
    assert "LegacyUnits.gyro: unknown unit 'rpm'" in capsys.readouterr().err
    assert main(["stream", "--source", "replay:x", "--model", str(target_copy), "--hold-shoulder"]) == 2
    assert ("holding the shoulder needs a wrist model that keeps the shoulder separate (kind armvec); drop "
            "--hold-shoulder") in capsys.readouterr().err


@pytest.mark.hostile("unwritable output")
def test_device_simulate_refuses_an_unwritable_mocap_path_at_once(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "file").write_text("")
    link = tmp_path / "device"
    for where, why in ((tmp_path / "file" / "take.csv", "cannot write the motion-capture file there ("),
                       (tmp_path, "it is a folder; name the motion-capture file to write, e.g. ")):
        assert main(["device", "simulate", "--mocap", str(where), "--link", str(link), "--reaches", "1"]) == 2
        assert f"imureach: error: {where}: {why}" in capsys.readouterr().err
        assert not link.exists()  # refused before the band was plugged in
