"""How the streaming predictor runs a target model online, one sample at a time.

A stepper is a target model's online form (its batch form is its kind's ``predict``): the
predictor pushes every sample's step inputs in arrival order, says when a reach starts, and asks
for the reach's target once the reach has ``first`` samples. ``run`` is the kind's graph on a
runtime (PyTorch or ONNX Runtime): float32 arrays in, a tuple of float32 arrays out.

- :class:`WindowStepper`: the target from the last H step inputs (LSTM-Pos, the plain LSTM).
- :class:`StateStepper`: a stateful model, one step per sample from the reach's start, its state
  an input and an output of the graph; cost per sample independent of the reach's length.
"""

from __future__ import annotations

from typing import Callable, Protocol

import numpy as np

Run = Callable[..., tuple[np.ndarray, ...]]


class Stepper(Protocol):
    first: int  # samples of a reach before its first target

    def reset(self) -> None:
        """The history is broken (a reset, a long gap): forget it; no reach is under way."""

    def start(self, samples: int) -> None:
        """A reach began with the last ``samples`` pushed samples (0: it begins with the next one)."""

    def push(self, step_input: np.ndarray) -> None:
        """(n_in,) float32 step inputs of one sample, in physical units."""

    def predict(self) -> np.ndarray:
        """(3,) float32 target of the current reach, m, board frame (it has ``first`` samples or more)."""

    def warm(self) -> None:
        """Run the model once on the latest inputs and discard the result; no state changes."""

    def extras(self) -> tuple[np.ndarray, ...]:
        """The graph's outputs between the target and the state at the last ``predict`` (a
        distribution's arrays, batch row removed); () for a kind that has none."""


class WindowStepper:
    """The target from the last ``window`` step inputs, as (1, H, n_in); a reach only sets when the
    first target is due (the predictor counts its samples)."""

    def __init__(self, run: Run, window: int, n_inputs: int) -> None:
        self.first = window
        self._run = run
        self._ring = np.zeros((2 * window, n_inputs), dtype=np.float32)  # each row twice: a window is a view
        self._count = 0

    def reset(self) -> None:
        pass  # the predictor asks for a target only once the reach holds a full window

    def start(self, samples: int) -> None:
        pass

    def push(self, step_input: np.ndarray) -> None:
        slot = self._count % self.first
        self._ring[slot] = self._ring[slot + self.first] = step_input
        self._count += 1

    def predict(self) -> np.ndarray:
        return self._run(self._window())[0][0]

    def warm(self) -> None:
        if self._count:
            self._run(self._window())

    def extras(self) -> tuple[np.ndarray, ...]:
        return ()

    def _window(self) -> np.ndarray:
        """(1, H, n_in) view of the last H step inputs, oldest first."""
        end = (self._count - 1) % self.first + self.first + 1
        return self._ring[None, end - self.first:end]


class StateStepper:
    """One graph step per sample of the reach: ``run(inputs (1, n_in), state) -> (target (1, 3), ...,
    state)``, the state last. A reach found ``samples`` late (onset detection confirms it after the
    motion began) is replayed from its start out of the last ``lookback`` inputs.

    With ``blocks``, the graph takes a block of consecutive samples, ``(1, L, n_in)``, and gives
    what follows the last of them: each sample is a block of one, and a replay is one call (at 60 Hz
    the 21 samples of a reach confirmed 0.35 s after it began cost one run's overhead, not 21)."""

    def __init__(self, run: Run, initial_state: np.ndarray, n_inputs: int, lookback: int,
                 blocks: bool = False) -> None:
        self.first = 1
        self._run, self._initial = run, initial_state.astype(np.float32)
        self._blocks = blocks
        self._ring = np.zeros((lookback + 1, n_inputs), dtype=np.float32)
        self._count = 0
        self.reset()

    def reset(self) -> None:
        self._state: np.ndarray | None = None  # None: no reach under way
        self._target: np.ndarray | None = None
        self._extras: tuple[np.ndarray, ...] = ()

    def start(self, samples: int) -> None:
        if samples > min(self._count, len(self._ring)):
            raise ValueError(f"a reach {samples} samples back is beyond the {len(self._ring)} kept")
        self._state = self._initial
        if samples == 0:
            return
        if self._blocks:
            rows = np.arange(self._count - samples, self._count) % len(self._ring)
            self._advance(self._ring[rows][None])
            return
        for k in range(samples, 0, -1):
            self._advance(self._ring[(self._count - k) % len(self._ring)][None])

    def push(self, step_input: np.ndarray) -> None:
        self._ring[self._count % len(self._ring)] = step_input
        self._count += 1
        if self._state is not None:
            self._advance(self._latest())

    def predict(self) -> np.ndarray:
        return self._target

    def extras(self) -> tuple[np.ndarray, ...]:
        return self._extras

    def warm(self) -> None:
        if self._state is not None and self._count:
            self._run(self._latest(), self._state)

    def _latest(self) -> np.ndarray:
        """The last pushed sample's inputs as the graph takes one: (1, n_in), or (1, 1, n_in) in blocks."""
        slot = (self._count - 1) % len(self._ring)
        return self._ring[None, slot:slot + 1] if self._blocks else self._ring[None, slot]

    def _advance(self, inputs: np.ndarray) -> None:
        """Run the graph from the current state on (1, n_in) inputs, or (1, L, n_in) in blocks."""
        outputs = self._run(inputs, self._state)
        self._target, self._state = outputs[0][0], outputs[-1]
        self._extras = tuple(output[0] for output in outputs[1:-1])
