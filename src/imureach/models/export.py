"""ONNX export of a checkpoint: ``model.onnx`` beside ``model.safetensors`` in each model folder.

The exported graph is the model kind's ``graph`` (``imureach.models.registry``; for the built-in
kinds the model's ``predict``, normalisation included), its inputs and outputs named by the kind,
each with a free batch dimension first. Each file names the weights (and model hash) it was
exported from, so a runtime refuses a stale export, and the export is checked against PyTorch on
probe inputs before it is kept.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import torch

from imureach.models.checkpoint import Checkpoint, CheckpointError
from imureach.models.registry import model_kind

ONNX_FILE = "model.onnx"
WEIGHTS_KEY = "imureach.weights_hash"
MODEL_KEY = "imureach.model_hash"  # weights and config (checkpoint version 2)
OPSET = 17
TOLERANCE_M = 1e-4  # 0.1 mm: float32 kernels differ between runtimes, models err by tens of mm


def onnx_session(path: Path, threads: int | None = 1):
    """An ONNX Runtime session on the CPU, single-threaded by default (None: a thread per core)."""
    import onnxruntime as ort

    from imureach.stream.threads import onnx_session_options

    return ort.InferenceSession(str(path), onnx_session_options(threads), providers=["CPUExecutionProvider"])


def example_inputs(checkpoint: Checkpoint, batch: int, seed: int = 0) -> dict[str, np.ndarray]:
    """Plausible float32 inputs for the graph, by name: around the model's training inputs."""
    return model_kind(checkpoint.kind).example_inputs(checkpoint.model, batch, np.random.default_rng(seed))


def torch_outputs(checkpoint: Checkpoint, inputs: dict[str, np.ndarray]) -> list[np.ndarray]:
    """The graph's outputs in PyTorch, in the kind's order."""
    graph = model_kind(checkpoint.kind).graph(checkpoint.model).eval()
    with torch.no_grad():
        outputs = graph(*(torch.from_numpy(value) for value in inputs.values()))
    return [t.numpy() for t in (outputs if isinstance(outputs, tuple) else (outputs,))]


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

    kind = model_kind(checkpoint.kind)
    target = folder / ONNX_FILE
    staging = folder / (ONNX_FILE + ".tmp")
    probe = example_inputs(checkpoint, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's notes on LSTM batch sizes and deprecations
        args = tuple(torch.from_numpy(v) for v in probe.values())
        torch.onnx.export(kind.graph(checkpoint.model).eval(), args, str(staging), input_names=list(probe),
                          output_names=list(kind.outputs),
                          dynamic_axes=_free_axes(kind, probe),
                          opset_version=OPSET, dynamo=False)
    graph = onnx.load(str(staging))
    onnx.helper.set_model_props(graph, {WEIGHTS_KEY: checkpoint.weights_hash, MODEL_KEY: checkpoint.model_hash,
                                        "imureach.kind": checkpoint.kind})
    onnx.save(graph, str(staging))
    _check_against_torch(checkpoint, staging)
    os.replace(staging, target)
    return target


def _free_axes(kind, probe: dict[str, np.ndarray]) -> dict[str, dict[int, str]]:
    """Every input's and output's batch axis, and a stateful kind's block of samples."""
    axes = {name: {0: "batch"} for name in (*probe, *kind.outputs)}
    if kind.step_blocks:
        axes[next(iter(probe))][1] = "samples"
    return axes


def _check_inputs(checkpoint: Checkpoint) -> list[dict[str, np.ndarray]]:
    """The inputs the export is checked on: 64 examples; for a graph that takes blocks, as one
    sample, as the export's probe block, and as the 21 samples a reach found late replays."""
    inputs = example_inputs(checkpoint, 64, seed=1)
    if not model_kind(checkpoint.kind).step_blocks:
        return [inputs]
    first = next(iter(inputs))
    return [inputs, {**inputs, first: inputs[first][:, :1]}, {**inputs, first: np.tile(inputs[first], (1, 7, 1))}]


def graph_ranks(checkpoint: Checkpoint) -> tuple[int, ...]:
    """The rank of each graph input this version exports for the checkpoint's kind."""
    return tuple(value.ndim for value in example_inputs(checkpoint, 1).values())


def _check_against_torch(checkpoint: Checkpoint, onnx_path: Path) -> None:
    session = onnx_session(onnx_path)
    worst = 0.0
    for inputs in _check_inputs(checkpoint):
        expected = torch_outputs(checkpoint, inputs)
        got = session.run(None, inputs)
        worst = max(worst, *(float(np.abs(g - e).max()) for g, e in zip(got, expected)))  # every output, states too
    if not worst <= TOLERANCE_M:
        onnx_path.unlink()
        raise CheckpointError(f"{onnx_path.parent}: ONNX export differs from PyTorch by {worst * 1000:.3f} mm "
                              f"(tolerance {TOLERANCE_M * 1000:g} mm); not written")
