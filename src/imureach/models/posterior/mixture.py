"""The cell posterior's mixture of Gaussians (probabilities (..., C), means and per-axis standard
deviations (..., C, 3), m): its point of least expected distance, and its highest-density regions.

The point of least expected distance is what a robot should drive to while the posterior is
spread: it minimises the expected distance to where the hand will be. It is taken as the
weighted geometric median of the components' means (Weiszfeld's iteration, a fixed number of
steps so that it exports to ONNX): each component's own spread, a few centimetres against the
cells' 10 cm pitch, is left out.

A region at level a is the highest-density region of the mixture holding mass a: the points whose
density is at least the (1 - a) quantile of the density of points drawn from the mixture. A
test target is "covered" at level a if its density reaches that threshold.
"""

from __future__ import annotations

import numpy as np
import torch

# the expected distance then within 1 mm of its minimum (tested; 95 % of spread posteriors within
# 0.04 mm): each step is a few graph operations, and 32 steps cost 0.35 ms of the 60 Hz budget
WEISZFELD_STEPS = 8
MIN_DISTANCE_M = 1e-4  # a mean this close to the iterate counts as this far (no division by zero)
REGION_DRAWS = 512  # points drawn per distribution to place a region's threshold
CHUNK = 64  # distributions per batch of draws (memory: CHUNK x REGION_DRAWS x C x 3 floats)


def least_expected_distance(probs: torch.Tensor, means: torch.Tensor) -> torch.Tensor:
    """(..., 3) m: the weighted geometric median of (..., C, 3) means with (..., C) weights."""
    point = (probs[..., None] * means).sum(-2)
    for _ in range(WEISZFELD_STEPS):
        distance = torch.linalg.vector_norm(means - point[..., None, :], dim=-1).clamp(min=MIN_DISTANCE_M)
        weights = probs / distance
        point = (weights[..., None] * means).sum(-2) / weights.sum(-1, keepdim=True)
    return point


def log_density(points: np.ndarray, probs: np.ndarray, means: np.ndarray, sds: np.ndarray) -> np.ndarray:
    """(N, S) log density (per m^3) of (N, S, 3) points under N mixtures ((N, C), (N, C, 3), (N, C, 3))."""
    inverse = 1.0 / (sds * sds)  # (N, C, 3)
    # sum over axes of (x - mu)^2 / sd^2, expanded so that the sums over axes are matrix products
    squared = (np.einsum("nsd,ncd->nsc", points * points, inverse)
               - 2.0 * np.einsum("nsd,ncd->nsc", points, means * inverse)
               + (means * means * inverse).sum(-1)[:, None])
    per_component = (-0.5 * squared - np.log(sds).sum(-1)[:, None] - 1.5 * np.log(2 * np.pi)
                     + np.log(np.maximum(probs, 1e-30))[:, None])
    top = per_component.max(-1, keepdims=True)
    return (top + np.log(np.exp(per_component - top).sum(-1, keepdims=True)))[..., 0]


def region_thresholds(probs: np.ndarray, means: np.ndarray, sds: np.ndarray, levels: tuple[float, ...],
                      seed: int = 0) -> np.ndarray:
    """(N, L) log densities: the edge of each of N mixtures' highest-density region at each level."""
    rng = np.random.default_rng(seed)
    out = np.empty((len(probs), len(levels)))
    for start in range(0, len(probs), CHUNK):
        p, m, s = probs[start:start + CHUNK], means[start:start + CHUNK], sds[start:start + CHUNK]
        out[start:start + CHUNK] = np.quantile(log_density(_draw(p, m, s, rng), p, m, s),
                                               1.0 - np.asarray(levels), axis=1).T
    return out


def covered(targets: np.ndarray, probs: np.ndarray, means: np.ndarray, sds: np.ndarray,
            levels: tuple[float, ...], seed: int = 0) -> np.ndarray:
    """(N, L) bool: whether each of (N, 3) m targets lies in its mixture's region at each level."""
    density = np.concatenate([log_density(targets[i:i + CHUNK, None], probs[i:i + CHUNK], means[i:i + CHUNK],
                                          sds[i:i + CHUNK]) for i in range(0, len(targets), CHUNK)])
    return density >= region_thresholds(probs, means, sds, levels, seed)


def _draw(probs: np.ndarray, means: np.ndarray, sds: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N, REGION_DRAWS, 3) m points drawn from N mixtures."""
    cumulative = np.cumsum(probs, axis=-1)
    u = rng.random((len(probs), REGION_DRAWS, 1)) * cumulative[:, None, -1:]
    component = np.minimum((u > cumulative[:, None]).sum(-1), probs.shape[-1] - 1)  # (N, S)
    rows = np.arange(len(probs))[:, None]
    return means[rows, component] + sds[rows, component] * rng.standard_normal((len(probs), REGION_DRAWS, 3))


def top_cells(probs: np.ndarray, k: int) -> np.ndarray:
    """(..., k) indices of the k most probable cells, most probable first."""
    return np.argsort(-probs, axis=-1)[..., :k]
