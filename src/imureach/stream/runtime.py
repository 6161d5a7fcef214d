"""Inference runtimes for the streaming predictor: PyTorch, or ONNX Runtime on exported files.

Both take float32 arrays in physical units and return metres; a runtime is built once per
model and called on every sample, so each call avoids allocation beyond its output.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
import torch

from imureach.errors import InputError
from imureach.models.checkpoint import Checkpoint, CheckpointError
from imureach.models.export import INPUT_NAME, MODEL_KEY, ONNX_FILE, WEIGHTS_KEY, onnx_session

RUNTIMES = ("torch", "onnx")


class ModelRuntime(Protocol):
    def __call__(self, inputs: np.ndarray) -> np.ndarray:
        """(B, ...) float32 model inputs -> (B, 3) float32 positions, m."""


class TorchRuntime:
    def __init__(self, checkpoint: Checkpoint) -> None:
        self.model = checkpoint.model.eval()

    def __call__(self, inputs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return self.model.predict(torch.from_numpy(inputs)).numpy()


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

    def __call__(self, inputs: np.ndarray) -> np.ndarray:
        return self.session.run(None, {INPUT_NAME: inputs})[0]


def make_runtime(name: str, checkpoint: Checkpoint, exported_with: Path | None = None,
                 onnx_threads: int | None = 1) -> ModelRuntime:
    """PyTorch's threads are the process's (``imureach.stream.threads.pin_threads``); ONNX
    Runtime's are the session's, ``onnx_threads``."""
    if name == "torch":
        return TorchRuntime(checkpoint)
    if name == "onnx":
        return OnnxRuntime(checkpoint, exported_with, onnx_threads)
    raise InputError(f"unknown runtime {name!r} (expected one of {', '.join(RUNTIMES)})")
