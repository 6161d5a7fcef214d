"""Checkpoint folders: exact round trip, what they carry, and every refusal with its message."""

from __future__ import annotations

import copy
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from imureach.data.dataset import Dataset
from imureach.data.schema import IMU_CHANNELS, UNITS
from imureach.features.sets import feature_channels
from imureach.models.checkpoint import (
    Checkpoint,
    CheckpointError,
    check_compatible,
    load_checkpoint,
    save_checkpoint,
)
from imureach.models.inference import predict_targets, predict_wrist
from imureach.train.data import episode_arrays
from imureach.train.target import train_target
from tests.trained_models import TINY_TARGET, TINY_TARGET_TRAIN, TINY_WRIST

MISSING = ("{file}: missing; a checkpoint folder holds checkpoint.json and model.safetensors "
           "(train one with `imureach train wrist` or `imureach train target`)")
TAMPERED = ("{file}: weights differ from the hash in checkpoint.json; the file was changed or damaged, "
            "restore it or retrain")


@pytest.fixture
def target_copy(saved_target_dir: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(saved_target_dir, tmp_path / "target"))


@pytest.fixture
def wrist_copy(saved_wrist_dir: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(saved_wrist_dir, tmp_path / "wrist"))


def message(error: pytest.ExceptionInfo) -> str:
    return str(error.value)


def test_wrist_round_trip(tiny_wrist: Checkpoint, saved_wrist_dir: Path, written_dataset: Dataset) -> None:
    loaded = load_checkpoint(saved_wrist_dir)
    imu = episode_arrays(written_dataset, "test").imu
    np.testing.assert_array_equal(predict_wrist(loaded, imu), predict_wrist(tiny_wrist, imu))
    assert loaded.kind == "wrist"
    assert loaded.model.config == tiny_wrist.model.config == TINY_WRIST
    assert isinstance(loaded.model.config.hidden_sizes, tuple)
    assert loaded.channels == tiny_wrist.channels == IMU_CHANNELS
    assert loaded.data_hash == tiny_wrist.data_hash == written_dataset.meta.content_hash
    assert loaded.data_hash.startswith("sha256:")
    assert loaded.sample_rate_hz == 60.0
    assert loaded.train_config == tiny_wrist.train_config
    assert loaded.history == tiny_wrist.history and len(loaded.history) == 2
    assert loaded.metrics == tiny_wrist.metrics
    assert loaded.weights_hash == tiny_wrist.weights_hash != ""
    assert loaded.parameter_count == tiny_wrist.parameter_count == 18 * 16 + 16 + 16 * 3 + 3
    assert loaded.wrist is None and loaded.path == saved_wrist_dir
    for key, value in tiny_wrist.model.state_dict().items():
        torch.testing.assert_close(loaded.model.state_dict()[key], value, rtol=0, atol=0)
    assert not loaded.model.training


def test_checkpoint_json_describes_the_model(saved_wrist_dir: Path, written_dataset: Dataset) -> None:
    meta = json.loads((saved_wrist_dir / "checkpoint.json").read_text())
    assert meta["format"] == "imureach.checkpoint" and meta["version"] == 2 and meta["kind"] == "wrist"
    assert meta["channels"] == list(IMU_CHANNELS)
    assert meta["units"] == {k: UNITS[k] for k in ("gyro", "accel", "mag", "position")}
    assert meta["n_inputs"] == 18
    assert meta["model_config"] == {"feature_set": "all", "hidden_sizes": [16], "dropout": 0.0}
    assert meta["data_hash"] == written_dataset.meta.content_hash
    digest = hashlib.sha256((saved_wrist_dir / "model.safetensors").read_bytes()).hexdigest()
    assert meta["weights_hash"] == f"sha256:{digest}"
    covered = {k: meta[k] for k in ("kind", "model_config", "channels", "units", "sample_rate_hz", "n_inputs",
                                    "weights_hash")}
    text = json.dumps({**covered, "wrist_model": None}, sort_keys=True, separators=(",", ":"))
    assert meta["model_hash"] == "sha256:" + hashlib.sha256(text.encode()).hexdigest()
    assert meta["metrics"]["status"] == "complete"
    assert meta["metrics"]["validation_sessions"] == [1]


def test_target_round_trip_carries_its_wrist_model(tiny_target: Checkpoint, saved_target_dir: Path,
                                                   written_dataset: Dataset) -> None:
    loaded = load_checkpoint(saved_target_dir)
    imu = episode_arrays(written_dataset, "test").imu
    expected = predict_targets(tiny_target, imu)
    predicted = predict_targets(loaded, imu)
    np.testing.assert_array_equal(predicted, expected)
    assert np.isnan(predicted[:, : TINY_TARGET.window - 1]).all()
    assert np.isfinite(predicted[:, TINY_TARGET.window - 1:]).all()
    assert loaded.kind == "target"
    assert loaded.model.config == tiny_target.model.config == TINY_TARGET
    assert loaded.channels == tiny_target.channels == ()  # LSTM-Pos reads wrist estimates only
    assert loaded.data_hash == tiny_target.data_hash == written_dataset.meta.content_hash
    assert loaded.train_config == tiny_target.train_config
    assert loaded.history == tiny_target.history
    # the wrist model travels inside the folder and is the very one the target model was trained on
    assert (saved_target_dir / "wrist" / "checkpoint.json").is_file()
    assert (saved_target_dir / "wrist" / "model.safetensors").is_file()
    assert loaded.wrist is not None and loaded.wrist.kind == "wrist"
    assert loaded.wrist.weights_hash == tiny_target.wrist.weights_hash
    meta = json.loads((saved_target_dir / "checkpoint.json").read_text())
    assert meta["wrist_model"] == {"weights_hash": loaded.wrist.weights_hash, "model_hash": loaded.wrist.model_hash,
                                   "path": "wrist"}
    assert loaded.model_hash == tiny_target.model_hash == meta["model_hash"] != loaded.wrist.model_hash
    np.testing.assert_array_equal(predict_wrist(loaded.wrist, imu), predict_wrist(tiny_target.wrist, imu))


def test_saved_folders_hold_no_pickles(saved_wrist_dir: Path, saved_target_dir: Path) -> None:
    for folder in (saved_wrist_dir, saved_target_dir):
        files = [p for p in folder.rglob("*") if p.is_file()]
        assert files
        assert {p.suffix for p in files} <= {".json", ".safetensors"}
        for path in files:
            assert not path.read_bytes().startswith(b"\x80")  # pickle protocol 2+ header
            assert not path.read_bytes().startswith(b"PK")  # torch.save zip archive


def test_saving_replaces_an_existing_folder(tiny_wrist: Checkpoint, wrist_copy: Path) -> None:
    (wrist_copy / "stale.txt").write_text("old")
    other = copy.copy(tiny_wrist)
    save_checkpoint(other, wrist_copy)
    assert sorted(p.name for p in wrist_copy.iterdir()) == ["checkpoint.json", "model.safetensors"]
    assert not list(wrist_copy.parent.glob(".wrist.tmp-*"))
    assert other.path == wrist_copy


@pytest.mark.hostile("tampered or damaged checkpoint")
@pytest.mark.parametrize("name", ["checkpoint.json", "model.safetensors"])
def test_missing_files_are_refused(wrist_copy: Path, name: str) -> None:
    (wrist_copy / name).unlink()
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(wrist_copy)
    assert message(error) == MISSING.format(file=wrist_copy / name)


def test_a_missing_folder_is_refused(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(tmp_path / "nowhere")
    assert message(error) == MISSING.format(file=tmp_path / "nowhere" / "checkpoint.json")


@pytest.mark.hostile("tampered or damaged checkpoint")
def test_tampered_weights_are_refused(wrist_copy: Path) -> None:
    weights = wrist_copy / "model.safetensors"
    tensors = load_file(weights)
    tensors["net.0.bias"] = tensors["net.0.bias"] + 0.01
    save_file(tensors, weights)
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(wrist_copy)
    assert message(error) == TAMPERED.format(file=weights)


@pytest.mark.hostile("tampered or damaged checkpoint")
def test_a_damaged_byte_is_refused(wrist_copy: Path) -> None:
    weights = wrist_copy / "model.safetensors"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0x01
    weights.write_bytes(bytes(data))
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(wrist_copy)
    assert message(error) == TAMPERED.format(file=weights)


@pytest.mark.hostile("tampered or damaged checkpoint")
def test_tampered_wrist_weights_inside_a_target_are_refused(target_copy: Path) -> None:
    weights = target_copy / "wrist" / "model.safetensors"
    tensors = load_file(weights)
    tensors["net.2.weight"] = tensors["net.2.weight"] * 1.01
    save_file(tensors, weights)
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(target_copy)
    assert message(error) == TAMPERED.format(file=weights)


@pytest.mark.hostile("tampered or damaged checkpoint")
def test_a_replaced_wrist_model_is_refused(tiny_wrist: Checkpoint, target_copy: Path) -> None:
    model = copy.deepcopy(tiny_wrist.model)
    with torch.no_grad():
        model.net[0].bias.add_(0.01)
    other = Checkpoint(model=model, kind="wrist", channels=tiny_wrist.channels,
                       sample_rate_hz=tiny_wrist.sample_rate_hz, data_hash=tiny_wrist.data_hash)
    save_checkpoint(other, target_copy / "wrist")  # a valid checkpoint on its own
    assert load_checkpoint(target_copy / "wrist").weights_hash == other.weights_hash
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(target_copy)
    assert message(error) == f"{target_copy / 'wrist'}: wrist model is not the one this target model was trained on"


@pytest.mark.hostile("tampered or damaged checkpoint")
def test_a_foreign_json_is_refused(wrist_copy: Path) -> None:
    meta_path = wrist_copy / "checkpoint.json"
    meta = json.loads(meta_path.read_text())
    meta["version"] = 3
    meta_path.write_text(json.dumps(meta))
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(wrist_copy)
    assert message(error) == (f"{meta_path}: not an imureach checkpoint of version 1 or 2 "
                              "(format 'imureach.checkpoint', version 3); upgrade imureach to read a newer version, "
                              "or retrain")


def test_compatible_with_its_own_data(saved_target_dir: Path, written_dataset: Dataset) -> None:
    loaded = load_checkpoint(saved_target_dir)
    check_compatible(loaded, written_dataset.meta)
    check_compatible(loaded.wrist, written_dataset.meta.replace(episode_length=1))  # a wrist model reads frames


def test_other_sample_rate_is_refused(saved_wrist_dir: Path, written_dataset: Dataset) -> None:
    loaded = load_checkpoint(saved_wrist_dir)
    with pytest.raises(CheckpointError) as error:
        check_compatible(loaded, written_dataset.meta.replace(sample_rate_hz=100.0))
    assert message(error) == (f"{saved_wrist_dir} was trained at 60 Hz, dataset is sampled at 100 Hz; "
                              "resample the data or train on data at this rate")


@pytest.mark.parametrize(("quantity", "unit"), [("gyro", "deg/s"), ("accel", "g"), ("mag", "mG"), ("position", "mm")])
def test_other_units_are_refused(saved_wrist_dir: Path, written_dataset: Dataset, quantity: str, unit: str) -> None:
    loaded = load_checkpoint(saved_wrist_dir)
    meta = written_dataset.meta.replace(units={**written_dataset.meta.units, quantity: unit})
    with pytest.raises(CheckpointError) as error:
        check_compatible(loaded, meta, where="dataset split 'test'")
    expected = f"{saved_wrist_dir} expects {quantity} in {UNITS[quantity]}, dataset split 'test' has {unit}"
    assert message(error) == expected


def test_episodes_shorter_than_the_window_are_refused(saved_target_dir: Path, written_dataset: Dataset) -> None:
    loaded = load_checkpoint(saved_target_dir)
    with pytest.raises(CheckpointError) as error:
        check_compatible(loaded, written_dataset.meta.replace(episode_length=9))
    assert message(error) == f"{saved_target_dir} needs windows of 10 samples, dataset episodes have 9"
    check_compatible(loaded, written_dataset.meta.replace(episode_length=10))  # exactly one window is enough


def test_missing_channels_are_refused_through_the_wrist_model(saved_target_dir: Path,
                                                              written_dataset: Dataset) -> None:
    loaded = load_checkpoint(saved_target_dir)
    meta = written_dataset.meta.replace(channels=tuple(c for c in IMU_CHANNELS if not c.startswith("wrist_gyro")))
    with pytest.raises(CheckpointError) as error:
        check_compatible(loaded, meta)
    assert message(error) == (f"{saved_target_dir / 'wrist'} reads channels "
                              f"{list(feature_channels('gyro')[:3])} that dataset does not have")


def test_a_target_model_on_positions_needs_a_wrist_model(written_dataset: Dataset) -> None:
    with pytest.raises(ValueError) as error:
        train_target(written_dataset, None, TINY_TARGET, TINY_TARGET_TRAIN, progress=False)
    assert message(error) == "target model input 'positions' needs a wrist model (--wrist CKPT)"


def test_training_refuses_a_wrist_model_from_other_data(tiny_wrist: Checkpoint, written_dataset: Dataset) -> None:
    other = copy.copy(tiny_wrist)
    other.sample_rate_hz = 100.0
    with pytest.raises(CheckpointError, match="was trained at 100 Hz, dataset is sampled at 60 Hz"):
        train_target(written_dataset, other, TINY_TARGET, TINY_TARGET_TRAIN, progress=False)
