"""What training the cell-posterior model needs beyond the recurrent model's: each reach's cell
index, the cells' anchors, and the calibration of its distribution on the held-out sessions.

Calibration, after the weights are chosen: first the probabilities' temperature, the one that
minimises the cells' cross-entropy on the held-out steps; then the standard deviations' scale,
found by bisection so that the 90 % regions (imureach.models.posterior.mixture) hold 90 % of the
held-out targets. Every ``CALIBRATION_STRIDE``-th step of every held-out reach is used.
"""

from __future__ import annotations

import numpy as np
import torch

from imureach.data.board import Board
from imureach.errors import InputError
from imureach.models.posterior import CellPosterior, PosteriorModelConfig
from imureach.models.posterior.mixture import covered

CALIBRATION_STRIDE = 12  # steps: 10 per 2 s reach
CALIBRATED_LEVEL = 0.9
TEMPERATURES = np.exp(np.linspace(np.log(0.25), np.log(4.0), 41))
SCALE_RANGE = (0.25, 6.0)
BISECTIONS = 10


def cell_indices(board: Board, config: PosteriorModelConfig, names: np.ndarray) -> np.ndarray:
    """(E,) int64: each reach's cell, as an index into ``board.cell_names()``."""
    if board.n_cells != config.cells:
        raise InputError(f"posterior model: the config has {config.cells} cells, the dataset's board "
                         f"{board.n_cells} ({board.columns} x {board.rows}); set cells={board.n_cells}")
    index = {name: k for k, name in enumerate(board.cell_names())}
    unknown = sorted({str(n) for n in names} - set(index))
    if unknown:
        raise InputError(f"posterior model: target cells {unknown[:3]} are not on the dataset's "
                         f"{board.columns} x {board.rows} board; check the dataset's board")
    return np.array([index[str(n)] for n in names], dtype=np.int64)


def cell_anchors(board: Board, cells: np.ndarray, final_wrist_m: np.ndarray) -> np.ndarray:
    """(C, 3) float32 m: each cell's mean final wrist in training; a cell no reach went to, its
    centre moved by the mean of the others' anchors from their centres."""
    centres = np.array([board.cell_centre(name) for name in board.cell_names()])
    anchors = np.full_like(centres, np.nan)
    for k in np.unique(cells):
        anchors[k] = final_wrist_m[cells == k].mean(axis=0)
    seen = np.isfinite(anchors[:, 0])
    anchors[~seen] = centres[~seen] + (anchors[seen] - centres[seen]).mean(axis=0)
    return anchors.astype(np.float32)


@torch.no_grad()
def calibrate(model: CellPosterior, inputs: np.ndarray, final_wrist_m: np.ndarray, cells: np.ndarray) -> dict:
    """Fit ``model``'s temperature and deviation scale on held-out reaches ((E, T, n_in) inputs,
    (E, 3) m final wrists, (E,) cells); returns what was fitted and the coverage before and after."""
    model.eval()
    hidden = model.hidden_sequence(torch.from_numpy(inputs))[:, ::CALIBRATION_STRIDE]
    logits, means, sds = (t.numpy().astype(np.float64) for t in model._raw_distribution(hidden))
    steps = logits.shape[1]
    logits, means, sds = logits.reshape(-1, logits.shape[-1]), means.reshape(-1, *means.shape[2:]), \
        sds.reshape(-1, *sds.shape[2:])
    labels = np.repeat(cells, steps)
    targets = np.repeat(final_wrist_m.astype(np.float64), steps, axis=0)
    temperature = min(TEMPERATURES, key=lambda t: _cross_entropy(logits / t, labels))
    probs = _softmax(logits / temperature)

    def coverage(scale: float) -> float:
        return float(covered(targets, probs, means, sds * scale, (CALIBRATED_LEVEL,))[:, 0].mean())

    before = coverage(1.0)
    low, high = np.log(SCALE_RANGE[0]), np.log(SCALE_RANGE[1])
    for _ in range(BISECTIONS):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if coverage(np.exp(middle)) < CALIBRATED_LEVEL else (low, middle)
    scale = float(np.exp(0.5 * (low + high)))
    model.temperature.fill_(float(temperature))
    model.sd_scale.fill_(scale)
    return {"temperature": round(float(temperature), 4), "sd_scale": round(scale, 4), "level": CALIBRATED_LEVEL,
            "coverage_before": round(before, 4), "coverage_after": round(coverage(scale), 4),
            "predictions": int(len(labels))}


def _softmax(logits: np.ndarray) -> np.ndarray:
    shifted = np.exp(logits - logits.max(-1, keepdims=True))
    return shifted / shifted.sum(-1, keepdims=True)


def _cross_entropy(logits: np.ndarray, labels: np.ndarray) -> float:
    shifted = logits - logits.max(-1, keepdims=True)
    log_probs = shifted - np.log(np.exp(shifted).sum(-1, keepdims=True))
    return float(-log_probs[np.arange(len(labels)), labels].mean())
