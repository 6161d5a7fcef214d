"""The paper's reverse curriculum as a schedule object with an explicit state machine.

Time steps (frames for the wrist model, windows for the target model) are admitted from the
start of each episode: the earliest, hardest ones first. When the training error of an epoch
falls below the threshold, the next block is admitted and the learning rate is reset; a stage
that does not reach the threshold within its epoch budget disqualifies the run.

States: ``training`` (some steps not yet admitted) -> ``complete`` (all admitted) or
``disqualified``. ``Direct`` training admits everything from the start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from imureach.errors import InputError


@dataclass(frozen=True)
class CurriculumConfig:
    enabled: bool = True
    block: int = 10  # time steps admitted per stage (paper: 10 frames for the wrist model)
    threshold_mm: float = 58.0  # paper's gamma_cl
    max_epochs_per_stage: int = 10

    def __post_init__(self) -> None:
        if self.block < 1 or self.max_epochs_per_stage < 1 or not 0 < self.threshold_mm < math.inf:  # NaN fails
            raise InputError("curriculum: block and max_epochs_per_stage must be >= 1, threshold_mm finite and > 0 "
                             f"(got block {self.block}, max_epochs_per_stage {self.max_epochs_per_stage}, "
                             f"threshold_mm {self.threshold_mm}; --curriculum-block, --curriculum-threshold)")


class State(str, Enum):
    TRAINING = "training"
    COMPLETE = "complete"
    DISQUALIFIED = "disqualified"


class Event(str, Enum):
    STAY = "stay"  # keep training on the admitted steps
    ADVANCE = "advance"  # next block admitted: reset the learning rate
    COMPLETED = "completed"  # the last block was passed: everything is admitted
    DISQUALIFIED = "disqualified"


class ReverseCurriculum:
    def __init__(self, config: CurriculumConfig, n_steps: int) -> None:
        self.config = config
        self.n_steps = n_steps
        self.admitted = min(config.block, n_steps) if config.enabled else n_steps
        self.state = State.TRAINING if self.admitted < n_steps else State.COMPLETE
        self.epochs_in_stage = 0
        self.stage = 0

    @property
    def fraction_reached(self) -> float:
        """Share of the time steps admitted so far (the tuner divides errors by its square)."""
        return self.admitted / self.n_steps

    def step(self, train_error_mm: float) -> Event:
        """Report one epoch's training error on the admitted steps; returns what happens next."""
        if self.state is not State.TRAINING:
            return Event.STAY
        self.epochs_in_stage += 1
        if train_error_mm < self.config.threshold_mm:
            self.admitted = min(self.admitted + self.config.block, self.n_steps)
            self.stage += 1
            self.epochs_in_stage = 0
            if self.admitted == self.n_steps:
                self.state = State.COMPLETE
                return Event.COMPLETED
            return Event.ADVANCE
        if self.epochs_in_stage >= self.config.max_epochs_per_stage:
            self.state = State.DISQUALIFIED
            return Event.DISQUALIFIED
        return Event.STAY

    def state_dict(self) -> dict:
        return {"admitted": self.admitted, "state": self.state.value, "epochs_in_stage": self.epochs_in_stage,
                "stage": self.stage}

    def load_state_dict(self, data: dict) -> None:
        self.admitted, self.state = data["admitted"], State(data["state"])
        self.epochs_in_stage, self.stage = data["epochs_in_stage"], data["stage"]
