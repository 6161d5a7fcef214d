"""ONNX export of a checkpoint: ``model.onnx`` beside ``model.safetensors`` in each model folder.

The exported graph is the model's ``predict`` (normalisation included), with a free batch
dimension. Each file names the weights (and model hash) it was exported from, so a runtime
refuses a stale export, and the export is checked against PyTorch on probe inputs before it is kept.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from imureach.models.checkpoint import Checkpoint, CheckpointError

ONNX_FILE = "model.onnx"
WEIGHTS_KEY = "imureach.weights_hash"
MODEL_KEY = "imureach.model_hash"  # weights and config (checkpoint version 2)
INPUT_NAME, OUTPUT_NAME = "inputs", "outputs"
OPSET = 17
TOLERANCE_M = 1e-4  # 0.1 mm: float32 kernels differ between runtimes, models err by tens of mm


class _Predict(nn.Module):
    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, inputs: torch.Tensor) -> torch.Tensor:
        return self.model.predict(inputs)


def onnx_session(path: Path, threads: int | None = 1):
    """An ONNX Runtime session on the CPU, single-threaded by default (None: a thread per core)."""
    import onnxruntime as ort

    from imureach.stream.threads import onnx_session_options

    return ort.InferenceSession(str(path), onnx_session_options(threads), providers=["CPUExecutionProvider"])


def example_inputs(checkpoint: Checkpoint, batch: int, seed: int = 0) -> np.ndarray:
    """Plausible float32 inputs for the model: its training inputs' mean and spread."""
    model = checkpoint.model
    rng = np.random.default_rng(seed)
    shape = (batch, model.config.window) if checkpoint.kind == "target" else (batch,)
    mean, scale = model.input_mean.numpy(), model.input_scale.numpy()
    return (mean + scale * rng.standard_normal(shape + mean.shape)).astype(np.float32)


def export_onnx(checkpoint: Checkpoint) -> list[Path]:
    """Write ``model.onnx`` into the checkpoint's folder (and its wrist model's); returns the files."""
    if checkpoint.path is None:
        raise CheckpointError("save the checkpoint before exporting it: the ONNX file is written beside it")
    files = [_export_one(checkpoint, Path(checkpoint.path))]
    if checkpoint.wrist is not None:
        files.append(_export_one(checkpoint.wrist, Path(checkpoint.wrist.path)))
    return files


def _export_one(checkpoint: Checkpoint, folder: Path) -> Path:
    import onnx

    target = folder / ONNX_FILE
    staging = folder / (ONNX_FILE + ".tmp")
    probe = torch.from_numpy(example_inputs(checkpoint, 2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's notes on LSTM batch sizes and deprecations
        torch.onnx.export(_Predict(checkpoint.model).eval(), (probe,), str(staging), input_names=[INPUT_NAME],
                          output_names=[OUTPUT_NAME], dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}},
                          opset_version=OPSET, dynamo=False)
    graph = onnx.load(str(staging))
    onnx.helper.set_model_props(graph, {WEIGHTS_KEY: checkpoint.weights_hash, MODEL_KEY: checkpoint.model_hash,
                                        "imureach.kind": checkpoint.kind})
    onnx.save(graph, str(staging))
    _check_against_torch(checkpoint, staging)
    os.replace(staging, target)
    return target


def _check_against_torch(checkpoint: Checkpoint, onnx_path: Path) -> None:
    inputs = example_inputs(checkpoint, 64, seed=1)
    with torch.no_grad():
        expected = checkpoint.model.predict(torch.from_numpy(inputs)).numpy()
    got = onnx_session(onnx_path).run(None, {INPUT_NAME: inputs})[0]
    worst = float(np.abs(got - expected).max())
    if not worst <= TOLERANCE_M:
        onnx_path.unlink()
        raise CheckpointError(f"{onnx_path.parent}: ONNX export differs from PyTorch by {worst * 1000:.3f} mm "
                              f"(tolerance {TOLERANCE_M * 1000:g} mm); not written")
