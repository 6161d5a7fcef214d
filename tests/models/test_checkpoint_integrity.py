"""Tampered and damaged checkpoints: the config is covered by model_hash, sizes are bounded even
with every hash recomputed, NaN weights are refused on save and on load, and every damage is one
CheckpointError line naming the file and the fix (also through the command line)."""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

from imureach.cli import main
from imureach.models.checkpoint import (
    Checkpoint,
    CheckpointError,
    _model_hash,
    _weights_hash,
    load_checkpoint,
    save_checkpoint,
)

RESTORE = "restore the checkpoint or retrain"
pytestmark = pytest.mark.hostile("tampered or damaged checkpoint")


@pytest.fixture
def target_copy(saved_target_dir: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(saved_target_dir, tmp_path / "target"))


@pytest.fixture
def wrist_copy(saved_wrist_dir: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(saved_wrist_dir, tmp_path / "wrist"))


def read_meta(folder: Path) -> dict:
    return json.loads((folder / "checkpoint.json").read_text())


def write_meta(folder: Path, meta: dict, rehash: bool = False) -> Path:
    """checkpoint.json as given; ``rehash``: with its hashes recomputed, as a hostile editor would."""
    if rehash:
        meta["weights_hash"] = _weights_hash(folder / "model.safetensors")
        if meta.get("version", 1) >= 2:
            meta["model_hash"] = _model_hash(meta)
    path = folder / "checkpoint.json"
    path.write_text(json.dumps(meta))
    return path


def refused(folder: Path) -> str:
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(folder)
    return str(error.value)


def test_a_changed_config_is_refused_by_the_model_hash(target_copy: Path) -> None:
    meta = read_meta(target_copy)
    meta["model_config"]["window"] = 12  # a valid size: only the hash can tell
    path = write_meta(target_copy, meta)
    assert refused(target_copy) == (f"{path}: the model's description differs from its model_hash; the file was "
                                    f"changed or damaged, {RESTORE}")


@pytest.mark.parametrize("field", ["channels", "sample_rate_hz", "kind"])
def test_every_behaviour_field_is_covered(wrist_copy: Path, field: str) -> None:
    meta = read_meta(wrist_copy)
    meta[field] = {"channels": meta["channels"][::-1], "sample_rate_hz": 100.0, "kind": "target"}[field]
    path = write_meta(wrist_copy, meta)
    assert refused(wrist_copy) == (f"{path}: the model's description differs from its model_hash; the file was "
                                   f"changed or damaged, {RESTORE}")


def test_a_changed_wrist_config_is_refused_through_the_target(target_copy: Path) -> None:
    meta = read_meta(target_copy / "wrist")
    meta["sample_rate_hz"] = 59.0  # the wrist folder rehashed on its own: a valid checkpoint
    write_meta(target_copy / "wrist", meta, rehash=True)
    assert load_checkpoint(target_copy / "wrist").sample_rate_hz == 59.0
    expected = f"{target_copy / 'wrist'}: wrist model is not the one this target model was trained on"
    assert refused(target_copy) == expected


@pytest.mark.parametrize(("key", "value", "bound"), [
    ("window", 10**9, "window must be a whole number from 1 to 600, got 1000000000"),
    ("branches", 10**7, "branches must be a whole number from 1 to 16, got 10000000"),
    ("hidden_size", 10**5, "hidden_size must be a whole number from 1 to 256, got 100000"),
])
def test_sizes_are_bounded_with_the_hashes_recomputed(target_copy: Path, key: str, value: int, bound: str) -> None:
    meta = read_meta(target_copy)
    meta["model_config"][key] = value
    path = write_meta(target_copy, meta, rehash=True)
    assert refused(target_copy) == f"{path} model_config: target model: {bound}; {RESTORE}"


def test_an_input_count_beside_the_config_is_refused(wrist_copy: Path) -> None:
    meta = read_meta(wrist_copy)
    meta["n_inputs"] = 10**9
    path = write_meta(wrist_copy, meta, rehash=True)
    assert refused(wrist_copy) == (f"{path}: n_inputs is 1000000000, but a wrist model on these channels and config "
                                   f"reads 18; {RESTORE}")


def test_a_version_1_checkpoint_is_still_read_and_bounded(target_copy: Path) -> None:
    for folder in (target_copy / "wrist", target_copy):
        meta = read_meta(folder)
        meta["version"] = 1
        del meta["model_hash"]
        meta.get("wrist_model", {}).pop("model_hash", None)
        write_meta(folder, meta)
    loaded = load_checkpoint(target_copy)
    assert loaded.model_hash == loaded.wrist.model_hash == ""
    assert loaded.model.config.window == 10
    meta = read_meta(target_copy)
    meta["model_config"]["branches"] = 10**7
    path = write_meta(target_copy, meta)
    assert refused(target_copy) == (f"{path} model_config: target model: branches must be a whole number from 1 to 16, "
                                    f"got 10000000; {RESTORE}")


def _poisoned(checkpoint: Checkpoint) -> Checkpoint:
    poisoned = copy.copy(checkpoint)
    poisoned.model = copy.deepcopy(checkpoint.model)
    with torch.no_grad():
        poisoned.model.net[0].bias[0] = float("nan")
    return poisoned


def test_nan_weights_are_not_saved(tiny_wrist: Checkpoint, tiny_target: Checkpoint, tmp_path: Path) -> None:
    with pytest.raises(CheckpointError) as error:
        save_checkpoint(_poisoned(tiny_wrist), tmp_path / "wrist")
    assert str(error.value) == (f"{tmp_path / 'wrist'}: not written, the wrist model's weights hold NaN or infinite "
                                "values (net.0.bias); the training diverged: lower --lr, or check the data")
    target = copy.copy(tiny_target)
    target.wrist = _poisoned(tiny_target.wrist)
    with pytest.raises(CheckpointError, match="target/wrist: not written, the wrist model's weights hold NaN"):
        save_checkpoint(target, tmp_path / "target")
    assert not (tmp_path / "wrist").exists() and not (tmp_path / "target").exists()


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_nan_weights_are_not_loaded(wrist_copy: Path, value: float) -> None:
    weights = wrist_copy / "model.safetensors"
    tensors = load_file(weights)
    tensors["net.2.weight"][0, 0] = value
    save_file(tensors, weights)
    write_meta(wrist_copy, read_meta(wrist_copy), rehash=True)
    assert refused(wrist_copy) == (f"{weights}: tensors net.2.weight hold NaN or infinite values; the model diverged "
                                   f"in training or the file was changed, {RESTORE}")


def test_a_zero_scale_is_not_loaded(wrist_copy: Path) -> None:
    weights = wrist_copy / "model.safetensors"
    tensors = load_file(weights)
    tensors["input_scale"][3] = 0.0
    save_file(tensors, weights)
    write_meta(wrist_copy, read_meta(wrist_copy), rehash=True)
    assert refused(wrist_copy) == (f"{weights}: input_scale holds zeros (inputs would be divided by zero); {RESTORE}")


# --- damaged files: one line each, naming the file and the fix --------------------------------------


def _truncate_weights(folder: Path) -> Path:
    weights = folder / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    write_meta(folder, read_meta(folder), rehash=True)
    return weights


def _drop_tensor(folder: Path) -> Path:
    weights = folder / "model.safetensors"
    tensors = load_file(weights)
    del tensors["net.0.bias"]
    save_file(tensors, weights)
    write_meta(folder, read_meta(folder), rehash=True)
    return weights


def _reshape_tensor(folder: Path) -> Path:
    weights = folder / "model.safetensors"
    tensors = load_file(weights)
    tensors["net.0.bias"] = torch.zeros(5)
    save_file(tensors, weights)
    write_meta(folder, read_meta(folder), rehash=True)
    return weights


def _meta_bytes(data: bytes):
    def damage(folder: Path) -> Path:
        (folder / "checkpoint.json").write_bytes(data)
        return folder / "checkpoint.json"
    return damage


def _meta_change(change, rehash: bool = True):
    def damage(folder: Path) -> Path:
        meta = read_meta(folder)
        change(meta)
        return write_meta(folder, meta, rehash)
    return damage


DAMAGES = {
    "truncated weights": (_truncate_weights, "{file}: not a readable safetensors file (Error while deserializing "
                                             "header: "),
    "missing tensor": (_drop_tensor, "{file}: tensors do not match the model in checkpoint.json (missing net.0.bias); "
                                     + RESTORE),
    "reshaped tensor": (_reshape_tensor, "{file}: tensor net.0.bias is torch.float32 [5], the model in checkpoint.json "
                                         "needs floating point [16]; " + RESTORE),
    "bad JSON": (_meta_bytes(b'{"format": "imureach.checkpoint",'), "{file}: not valid JSON (Expecting property name "
                                                                   "enclosed in double quotes: line 1 column 34 "
                                                                   "(char 33)); " + RESTORE),
    "not UTF-8": (_meta_bytes(b'{"format": "\xff"}'), "{file}: not UTF-8 text; " + RESTORE),
    "too large": (_meta_bytes(b" " * (64 << 20) + b"{}"), "{file}: 67108866 bytes, more than any checkpoint's "
                                                         "description (64 MiB at most); " + RESTORE),
    "a list": (_meta_bytes(b"[1, 2]"), "{file}: expected a JSON object at the top level; " + RESTORE),
    "missing key": (_meta_change(lambda m: m.pop("channels")),
                    "{file}: channels missing (expected a list of distinct IMU channel names); " + RESTORE),
    "wrong type": (_meta_change(lambda m: m.update(channels=5)),
                   "{file}: channels is 5 (expected a list of distinct IMU channel names); " + RESTORE),
    "rate as text": (_meta_change(lambda m: m.update(sample_rate_hz="60 Hz")),
                     "{file}: sample_rate_hz is '60 Hz' (expected a finite positive rate in Hz, e.g. 60); " + RESTORE),
    "infinite rate": (_meta_change(lambda m: m.update(sample_rate_hz=1e999)),
                      "{file}: sample_rate_hz is inf (expected a finite positive rate in Hz, e.g. 60); " + RESTORE),
    "config type": (_meta_change(lambda m: m["model_config"].update(hidden_sizes="16")),
                    "{file} model_config.hidden_sizes: expected a list, got '16'; " + RESTORE),
    "unknown config key": (_meta_change(lambda m: m["model_config"].update(layers=3)),
                           "{file} model_config: unknown key(s) ['layers']; known keys are ['dropout', 'feature_set', "
                           "'hidden_sizes']; " + RESTORE),
    "missing hash": (_meta_change(lambda m: m.pop("model_hash"), rehash=False),
                     "{file}: model_hash missing (expected a string); " + RESTORE),
    "other units": (_meta_change(lambda m: m["units"].update(gyro="deg/s")),
                    "{file}: units is {{'gyro': 'deg/s', 'accel': 'm/s^2', 'mag': 'uT', 'position': 'm'}} (expected "
                    "{{'gyro': 'rad/s', 'accel': 'm/s^2', 'mag': 'uT', 'position': 'm'}}); " + RESTORE),
}


@pytest.mark.parametrize("name", DAMAGES)
def test_damage_is_one_line_through_the_command(wrist_copy: Path, name: str, capsys: pytest.CaptureFixture) -> None:
    damage, expected = DAMAGES[name]
    file = damage(wrist_copy)
    assert main(["export", str(wrist_copy)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("imureach: error: " + expected.format(file=file)), err
    assert err.count("\n") == 1 and "Traceback" not in err
