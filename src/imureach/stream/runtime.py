"""Inference runtimes for the streaming predictor: PyTorch, or ONNX Runtime on exported files.

Both run the model kind's graph (``imureach.models.registry``): float32 arrays in physical units
in, in the graph's input order, and its outputs out as a tuple, positions (m) first. A runtime is
built once per model and called on every sample, so each call avoids allocation beyond its output.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint, CheckpointError
from imureach.models.export import MODEL_KEY, ONNX_FILE, WEIGHTS_KEY, graph_ranks, onnx_session
from imureach.models.registry import model_kind

RUNTIMES = ("torch", "onnx")


class ModelRuntime(Protocol):
    def __call__(self, *inputs: np.ndarray) -> tuple[np.ndarray, ...]:
        """(B, ...) float32 graph inputs -> its (B, ...) float32 outputs: (B, 3) positions, m, first."""


class TorchRuntime:
    def __init__(self, checkpoint: Checkpoint) -> None:
        self.graph = model_kind(checkpoint.kind).graph(checkpoint.model.eval()).eval()

    def __call__(self, *inputs: np.ndarray) -> tuple[np.ndarray, ...]:
        with torch.inference_mode():
            outputs = self.graph(*(torch.from_numpy(x) for x in inputs))
        return tuple(t.numpy() for t in outputs) if isinstance(outputs, tuple) else (outputs.numpy(),)


class OnnxRuntime:
    def __init__(self, checkpoint: Checkpoint, exported_with: Path | None = None, threads: int | None = 1) -> None:
        """``exported_with``: the checkpoint folder to name in the fix (a target model's, for its wrist model);
        ``threads``: the session's intra- and inter-op threads (None: ONNX Runtime's default, one per core)."""
        path = Path(checkpoint.path or ".") / ONNX_FILE
        exported_with = exported_with or checkpoint.path
        if not path.is_file():
            raise CheckpointError(f"{path}: missing; export the model first with `imureach export {exported_with}`")
        self.session = onnx_session(path, threads)
        exported = self.session.get_modelmeta().custom_metadata_map
        if exported.get(WEIGHTS_KEY) != checkpoint.weights_hash or (
                checkpoint.model_hash and exported.get(MODEL_KEY) != checkpoint.model_hash):
            raise CheckpointError(f"{path}: exported from other weights than {checkpoint.path}; "
                                  f"re-export with `imureach export {exported_with}`")
        if tuple(len(i.shape) for i in self.session.get_inputs()) != graph_ranks(checkpoint):
            raise CheckpointError(f"{path}: exported by an earlier version of imureach, whose graph takes other "
                                  f"inputs (for a stateful model, one sample per call, not a block); re-export "
                                  f"with `imureach export {exported_with}`")
        self._names = [i.name for i in self.session.get_inputs()]

    def __call__(self, *inputs: np.ndarray) -> tuple[np.ndarray, ...]:
        return tuple(self.session.run(None, dict(zip(self._names, inputs))))


def make_runtime(name: str, checkpoint: Checkpoint, exported_with: Path | None = None,
                 onnx_threads: int | None = 1) -> ModelRuntime:
    """PyTorch's threads are the process's (``imureach.stream.threads.pin_threads``); ONNX
    Runtime's are the session's, ``onnx_threads``."""
    if name == "torch":
        return TorchRuntime(checkpoint)
    if name == "onnx":
        return OnnxRuntime(checkpoint, exported_with, onnx_threads)
    raise InputError(f"unknown runtime {name!r} (expected one of {', '.join(RUNTIMES)})")
