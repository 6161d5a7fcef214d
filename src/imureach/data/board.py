"""The collection board: 7 columns A-G by 6 rows 0-5 of square cells in the plane y = 0.

Board frame (all positions in imureach are in it, in metres):
origin at the centre of the board's surface; x horizontal, to the right as seen by a person
facing the board; z vertically up; y = z x x, horizontal and pointing into the board, so the
person stands at y < 0. Column A is the leftmost (smallest x), row 0 the lowest (smallest z).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from imureach.errors import InputError

_CELL_PATTERN = re.compile(r"^([A-Z])(\d+)$")


@dataclass(frozen=True)
class Board:
    """Geometry of the collection board."""

    columns: int = 7
    rows: int = 6
    cell_size_m: float = 0.10
    centre_height_m: float = 1.20  # board centre above the floor

    def __post_init__(self) -> None:
        if not 1 <= self.columns <= 26:
            raise InputError(f"board.columns must be 1..26 (letters A-Z), got {self.columns}")
        if self.rows < 1:
            raise InputError(f"board.rows must be at least 1, got {self.rows}")
        if self.cell_size_m <= 0:
            raise InputError(f"board.cell_size_m must be positive, got {self.cell_size_m}")

    @property
    def n_cells(self) -> int:
        return self.columns * self.rows

    @property
    def width_m(self) -> float:
        return self.columns * self.cell_size_m

    @property
    def height_m(self) -> float:
        return self.rows * self.cell_size_m

    def cell_names(self) -> list[str]:
        """All cells, column-major: A0, A1, ..., G5."""
        return [f"{chr(65 + c)}{r}" for c in range(self.columns) for r in range(self.rows)]

    def cell_index(self, name: str) -> tuple[int, int]:
        """(column, row) of a cell name such as ``"C3"``."""
        match = _CELL_PATTERN.match(name)
        if not match:
            raise InputError(f"cell name {name!r} is not a column letter and a row number, e.g. 'C3'")
        column, row = ord(match.group(1)) - 65, int(match.group(2))
        if column >= self.columns or row >= self.rows:
            raise InputError(
                f"cell {name!r} is outside the {self.columns}x{self.rows} board "
                f"(columns A-{chr(64 + self.columns)}, rows 0-{self.rows - 1})"
            )
        return column, row

    def cell_centre(self, name: str) -> np.ndarray:
        """(3,) float, m, board frame: centre of the cell on the board surface (y = 0)."""
        column, row = self.cell_index(name)
        x = (column + 0.5) * self.cell_size_m - self.width_m / 2
        z = (row + 0.5) * self.cell_size_m - self.height_m / 2
        return np.array([x, 0.0, z])

    def _column_row(self, x_m, z_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Column, row and whether on the board, of points given by their board x and z (m)."""
        column = np.floor((np.asarray(x_m) + self.width_m / 2) / self.cell_size_m).astype(int)
        row = np.floor((np.asarray(z_m) + self.height_m / 2) / self.cell_size_m).astype(int)
        return column, row, (column >= 0) & (column < self.columns) & (row >= 0) & (row < self.rows)

    def cell_at(self, x_m: float, z_m: float) -> str:
        """The cell name of one point (board x and z, m); '' off the board. For per-sample use."""
        column, row, inside = self._column_row(x_m, z_m)
        return f"{chr(65 + int(column))}{int(row)}" if inside else ""

    def cell_of(self, x_m: np.ndarray, z_m: np.ndarray) -> np.ndarray:
        """Cell names (object array) of points given by their board x and z (m); '' off the board."""
        column, row, inside = self._column_row(x_m, z_m)
        names = np.array([f"{chr(65 + c)}{r}" for c, r in zip(column.ravel(), row.ravel())], dtype=object)
        names = names.reshape(column.shape)
        names[~inside] = ""
        return names
