"""Acting on a target's distribution over the board's cells (a cell-posterior model's).

While the posterior is spread the robot drives to its point of least expected distance (the
stream's ``target_m``): wherever the reach ends, it has the least way to go on average. Once one
cell holds ``commit_p`` of the probability, the robot commits to that cell's mean and stays with
it, following its mean, until the cell falls below ``release_p`` (then back to the point of least
expected distance) or another cell reaches ``commit_p``. The hysteresis keeps the goal from
flickering between a cell and the point while the probability hovers near the threshold.
A prediction without a distribution (another model kind, or a version-1 stream) is driven to
as before: its ``target_m``.

Once the stream says the reach's motion is over (flag ``stopped``: both bands at rest since the
hand moved, imureach.stream.onset.StopDetector), the reach has ended where the hand is: the robot
drives to the mean of the wrist estimates since. A distribution's point of least expected distance
is no hand's place, while the wrist estimate reads the pose the hand now holds, and its mean over
the rest averages its noise, as the reactive robot's goal does. The goal stays there until the next
reach (``reset``), also once the flag is gone (a tremor, the hand-over's end), unless the stream
flags a later stop in the same reach (the hand paused on its way, then went on nearer the board):
the goal is then the mean since that one (the message's ``stops`` counts them, so that a lost
message between does not merge the two). By default only for
a prediction with a distribution (``stopped_hand``): a point target model such as LSTM-Pos reads the
wrist estimates itself at the reach's end, with what it learnt of them, and the rule did not help
it (docs/benchmarks.md, rendezvous-posterior).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.errors import InputError
from imureach.stream.listen import MAX_TEXT, point, real

MAX_CELLS = 64  # a message's distribution lists at most this many cells (the stream sends 8)
STOPPED_HAND = ("distribution", "always", "off")  # CommitConfig.stopped_hand


@dataclass(frozen=True)
class CommitConfig:
    commit_p: float = 0.8  # a cell this probable: drive to it
    release_p: float = 0.5  # a committed cell less probable than this: back to the point of least expected distance
    # the motion over (flag "stopped"), drive to the wrist estimates' mean since: "distribution", for a
    # prediction that carries one; "always", also for a point target (or none); "off"
    stopped_hand: str = "distribution"

    def __post_init__(self) -> None:
        if self.stopped_hand not in STOPPED_HAND:
            raise InputError(f"stopped_hand must be one of {', '.join(STOPPED_HAND)}, got {self.stopped_hand!r}")
        if not (isinstance(self.commit_p, (int, float)) and isinstance(self.release_p, (int, float))
                and 0.0 < self.release_p < self.commit_p <= 1.0):
            raise InputError(f"commit_p and release_p must satisfy 0 < release_p < commit_p <= 1, got commit_p="
                             f"{self.commit_p!r}, release_p={self.release_p!r}")


@dataclass(frozen=True)
class Distribution:
    """The part of a target distribution the robot acts on: cell names, their probabilities and
    means (n, 3) m, board frame."""

    cells: tuple[str, ...]
    probs: np.ndarray
    means_m: np.ndarray


class CommitPolicy:
    def __init__(self, config: CommitConfig = CommitConfig()) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """A new reach: nothing committed, the hand not stopped."""
        self.committed: str | None = None
        self._stop_sum_m = np.zeros(3)
        self._stop_count = 0
        self._stop_of: int | None = None  # the stream's count of the stop the mean is of

    @property
    def at_stop(self) -> bool:
        """Whether the goal is the stopped hand's (the wrist estimates' mean since the motion ended)."""
        return self._stop_count > 0

    def goal(self, target_m: np.ndarray | None, distribution: Distribution | None = None,
             wrist_m: np.ndarray | None = None, stopped: bool = False, stops: int | None = None) -> np.ndarray | None:
        """(3,) m: where to drive, given the prediction's point ``target_m`` (None: none yet), its
        distribution, its wrist estimate, whether the stream said the motion is over (flag
        ``stopped``) and its count of the reach's stops (``stops``; None: a stream that gives none);
        None: nowhere yet. Call it once per prediction, in order (messages may be missing between):
        it keeps the reach's state (the cell committed to, the stopped hand's running mean)."""
        mode = self.config.stopped_hand
        applies = mode == "always" or (mode == "distribution" and distribution is not None)
        if stopped and wrist_m is not None and applies:
            if stops is not None and stops != self._stop_of:  # a later stop: the hand paused, went on, ends here
                self._stop_sum_m, self._stop_count, self._stop_of = np.zeros(3), 0, stops
            self._stop_sum_m += np.asarray(wrist_m, np.float64)
            self._stop_count += 1
            self.committed = None  # the goal is the hand's place, no cell's
        if self.at_stop:
            return self._stop_sum_m / self._stop_count
        if target_m is None or distribution is None:
            return target_m
        probs = dict(zip(distribution.cells, distribution.probs))
        if self.committed is not None and probs.get(self.committed, 0.0) < self.config.release_p:
            self.committed = None
        top = int(np.argmax(distribution.probs))
        if distribution.probs[top] >= self.config.commit_p:
            self.committed = distribution.cells[top]
        if self.committed is None:
            return target_m
        return distribution.means_m[distribution.cells.index(self.committed)]


def from_prediction(distribution) -> Distribution | None:
    """The predictor's CellDistribution (imureach.stream.predictor) as the policy reads it."""
    if distribution is None:
        return None
    return Distribution(distribution.cells, np.asarray(distribution.probs, float),
                        np.asarray(distribution.means_m, float))


def from_message(message: dict) -> Distribution | None:
    """A message's ``target_distribution`` as the policy reads it; None where it is absent (a
    version-1 message, a model without one) or malformed in any way: lists of different or
    excessive lengths, a name that is not a short string, a probability outside [0, 1] or summing
    above 1, a mean that is not three finite numbers. Never raises."""
    fields = message.get("target_distribution")
    if not isinstance(fields, dict):
        return None
    cells, probs, means = fields.get("cells"), fields.get("p"), fields.get("mean_m")
    if not all(isinstance(v, list) for v in (cells, probs, means)) or not 1 <= len(cells) <= MAX_CELLS \
            or len(probs) != len(cells) or len(means) != len(cells):
        return None
    if not all(isinstance(c, str) and len(c) <= MAX_TEXT for c in cells) or len(set(cells)) != len(cells):
        return None
    p = [real(v) for v in probs]
    xyz = [point(v) for v in means]
    if None in p or None in xyz or not all(0.0 <= v <= 1.0 for v in p) or sum(p) > 1.0 + 1e-3:
        return None
    return Distribution(tuple(cells), np.array(p), np.array(xyz))
