"""Self-contained model checkpoints: a folder with ``model.safetensors`` and ``checkpoint.json``.

The JSON holds everything needed to use and to trust the weights: the model kind and config,
the input channels with units and sample rate, the training data's content hash, the training
config and history, final metrics and a hash of the weights. A target model's checkpoint holds
the wrist model it depends on in ``wrist/`` (and names it by hash), so one folder is all a
deployment needs. Loading imports no training code.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from safetensors.torch import load_file, save_file

import imureach
from imureach.atomic import write_folder
from imureach.config import from_dict, to_dict
from imureach.data.meta import DatasetMeta
from imureach.data.schema import UNITS
from imureach.errors import ImureachError
from imureach.models.target import TargetLSTM, TargetModelConfig
from imureach.models.wrist import WristMLP, WristModelConfig

FORMAT = "imureach.checkpoint"
VERSION = 1
WEIGHTS_FILE = "model.safetensors"
META_FILE = "checkpoint.json"
WRIST_DIR = "wrist"


class CheckpointError(ImureachError, ValueError):
    """A checkpoint that cannot be used, or used with this data; the message names the mismatch."""


@dataclass
class Checkpoint:
    model: WristMLP | TargetLSTM
    kind: str  # "wrist" | "target"
    channels: tuple[str, ...]  # raw IMU channels the model reads, in order
    sample_rate_hz: float
    data_hash: str
    train_config: dict[str, Any] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)
    metrics: dict[str, Any] = field(default_factory=dict)
    wrist: "Checkpoint | None" = None  # a target model's wrist model
    weights_hash: str = ""
    path: Path | None = None

    @property
    def parameter_count(self) -> int:
        return sum(p.numel() for p in self.model.parameters())


def _weights_hash(path: Path) -> str:
    return "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()


def save_checkpoint(checkpoint: Checkpoint, path: str | os.PathLike) -> Path:
    """Write atomically to folder ``path`` (replacing it); returns the path."""
    target = Path(path)
    write_folder(target, lambda staging: _write(checkpoint, staging))
    checkpoint.path = target
    return target


def _write(checkpoint: Checkpoint, folder: Path) -> None:
    weights = folder / WEIGHTS_FILE
    save_file({k: v.contiguous() for k, v in checkpoint.model.state_dict().items()}, weights)
    checkpoint.weights_hash = _weights_hash(weights)
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "kind": checkpoint.kind,
        "imureach_version": imureach.__version__,
        "model_config": to_dict(checkpoint.model.config),
        "channels": list(checkpoint.channels),
        "units": {k: UNITS[k] for k in ("gyro", "accel", "mag", "position")},
        "sample_rate_hz": checkpoint.sample_rate_hz,
        "n_inputs": int(checkpoint.model.input_mean.numel()),
        "parameter_count": checkpoint.parameter_count,
        "data_hash": checkpoint.data_hash,
        "weights_hash": checkpoint.weights_hash,
        "train_config": checkpoint.train_config,
        "history": checkpoint.history,
        "metrics": checkpoint.metrics,
    }
    if checkpoint.wrist is not None:
        (folder / WRIST_DIR).mkdir()
        _write(checkpoint.wrist, folder / WRIST_DIR)
        meta["wrist_model"] = {"weights_hash": checkpoint.wrist.weights_hash, "path": WRIST_DIR}
    (folder / META_FILE).write_text(json.dumps(meta, indent=2) + "\n")


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    folder = Path(path)
    meta_path, weights_path = folder / META_FILE, folder / WEIGHTS_FILE
    for file in (meta_path, weights_path):
        if not file.is_file():
            raise CheckpointError(f"{file}: missing; a checkpoint folder holds {META_FILE} and {WEIGHTS_FILE} "
                                  "(train one with `imureach train wrist` or `imureach train target`)")
    meta = json.loads(meta_path.read_text())
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise CheckpointError(f"{meta_path}: not an imureach checkpoint of version {VERSION} "
                              f"(format {meta.get('format')!r}, version {meta.get('version')!r})")
    if _weights_hash(weights_path) != meta["weights_hash"]:
        raise CheckpointError(f"{weights_path}: weights differ from the hash in {META_FILE}; the file was "
                              "changed or damaged, restore it or retrain")
    model = _build_model(meta, meta_path)
    model.load_state_dict(load_file(weights_path))
    model.eval()
    wrist = None
    if meta["kind"] == "target":
        wrist = load_checkpoint(folder / meta["wrist_model"]["path"])
        if wrist.weights_hash != meta["wrist_model"]["weights_hash"]:
            raise CheckpointError(f"{folder / WRIST_DIR}: wrist model is not the one this target model was trained on")
    return Checkpoint(
        model=model, kind=meta["kind"], channels=tuple(meta["channels"]), sample_rate_hz=meta["sample_rate_hz"],
        data_hash=meta["data_hash"], train_config=meta["train_config"], history=meta["history"],
        metrics=meta["metrics"], wrist=wrist, weights_hash=meta["weights_hash"], path=folder,
    )


def _build_model(meta: dict[str, Any], where: Path) -> WristMLP | TargetLSTM:
    if meta["kind"] == "wrist":
        return WristMLP(from_dict(WristModelConfig, meta["model_config"], str(where)), meta["n_inputs"])
    if meta["kind"] == "target":
        return TargetLSTM(from_dict(TargetModelConfig, meta["model_config"], str(where)), meta["n_inputs"])
    raise CheckpointError(f"{where}: unknown model kind {meta['kind']!r} (expected 'wrist' or 'target')")


def check_compatible(checkpoint: Checkpoint, meta: DatasetMeta, where: str = "dataset") -> None:
    """Refuse a model used on data with other channels, units or sample rate."""
    name = checkpoint.path or "model"
    missing = [c for c in checkpoint.channels if c not in meta.channels]
    if missing:
        raise CheckpointError(f"{name} reads channels {missing} that {where} does not have")
    for quantity in ("gyro", "accel", "mag", "position"):
        if meta.units.get(quantity) != UNITS[quantity]:
            raise CheckpointError(f"{name} expects {quantity} in {UNITS[quantity]}, {where} has {meta.units.get(quantity)}")
    if abs(meta.sample_rate_hz - checkpoint.sample_rate_hz) > 1e-6:
        raise CheckpointError(
            f"{name} was trained at {checkpoint.sample_rate_hz:g} Hz, {where} is sampled at {meta.sample_rate_hz:g} Hz; "
            "resample the data or train on data at this rate"
        )
    window = getattr(checkpoint.model.config, "window", 1)
    if meta.episode_length < window:
        raise CheckpointError(f"{name} needs windows of {window} samples, {where} episodes have {meta.episode_length}")
    if checkpoint.wrist is not None:
        check_compatible(checkpoint.wrist, meta, where)
