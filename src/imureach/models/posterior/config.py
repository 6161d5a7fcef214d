"""Configuration of the cell-posterior target model."""

from __future__ import annotations

from dataclasses import dataclass

from imureach.errors import InputError
from imureach.models.recurrent.config import RecurrentModelConfig

MAX_CELLS = 26 * 26  # the largest board imureach names (columns A-Z)


@dataclass(frozen=True)
class PosteriorModelConfig(RecurrentModelConfig):
    """The recurrent model's GRU (its fields and defaults), and a head giving for each of the
    board's ``cells``: a probability, an offset from the cell's anchor (the mean final wrist of the
    training reaches to it) of at most ``offset_range_m`` per axis, and a standard deviation per
    axis of at least ``min_sd_m``."""

    cells: int = 42  # the board's cells (its n_cells), in Board.cell_names() order
    offset_range_m: float = 0.10  # a cell's mean keeps within this of its anchor, per axis
    min_sd_m: float = 0.005  # no component narrower than this, per axis
    head_hidden: int = 64
    # the loss's weight on the point's Euclidean error, per cm (beside the cells' cross-entropy and
    # the true cell's negative log-likelihood, nats): the point is what a robot drives to
    point_weight: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if isinstance(self.cells, bool) or not isinstance(self.cells, int) or not 2 <= self.cells <= MAX_CELLS:
            raise InputError(f"posterior model: cells must be a whole number from 2 to {MAX_CELLS}, got {self.cells!r}")
        if isinstance(self.point_weight, bool) or not isinstance(self.point_weight, (int, float)) \
                or not 0.0 <= self.point_weight <= 100.0:
            raise InputError(f"posterior model: point_weight must be from 0 to 100, got {self.point_weight!r}")
        for name, low, high in (("offset_range_m", 0.001, 1.0), ("min_sd_m", 0.0001, 0.5)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
                raise InputError(f"posterior model: {name} must be from {low} to {high} m, got {value!r}")
