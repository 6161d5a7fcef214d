"""The one place figures are made and saved: matplotlib's off-screen backend and one resolution.

Every figure module in ``viz/`` takes ``plt`` from here, so the backend is chosen before pyplot
is first imported, whichever figure a program draws first."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # figures are files, never windows: works without a display
import matplotlib.pyplot as plt  # noqa: E402

DPI = 110  # dots per inch of every PNG: a figure of 10 x 4 inches is 1100 x 440 pixels

__all__ = ["DPI", "plt", "save_figure"]


def save_figure(fig, path: str | Path, crop: bool = False) -> Path:
    """Write ``fig`` as a PNG at ``DPI`` (creating the folder), close it and return the path.

    ``crop`` trims the margins to what is drawn: for figures laid out by another library
    (Optuna's plots), whose labels may reach past the figure's edge."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI, bbox_inches="tight" if crop else None)
    plt.close(fig)
    return out
