"""Damaged motion-capture exports: each is refused with a message naming the file, never an
IndexError or UnicodeDecodeError."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imureach.errors import InputError
from imureach.record.mocap import generic_columns, read_mocap, write_generic, write_motive
from tests.record.test_mocap import a_take, poses


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


@pytest.mark.hostile("motion-capture file")
def test_a_generic_header_without_frames(tmp_path: Path) -> None:
    path = tmp_path / "take.csv"
    path.write_text(",".join(generic_columns()) + "\n")
    with pytest.raises(InputError, match=rf"^{path}: a header and no frames; export the take again with its frames$"):
        read_mocap(path)


@pytest.mark.hostile("motion-capture file")
def test_motive_frames_cut_short_read_as_unseen(tmp_path: Path) -> None:
    path = tmp_path / "take.csv"
    write_motive(a_take(), path, poses(50))
    lines = _lines(path)
    path.write_text("\n".join(lines[:7] + [",".join(line.split(",")[:9]) for line in lines[7:]]) + "\n")  # pose only
    with pytest.raises(InputError, match=rf"^{path}: the wrist marker is never seen$"):
        read_mocap(path)


@pytest.mark.hostile("motion-capture file")
def test_motive_header_lines_of_different_lengths(tmp_path: Path) -> None:
    path = tmp_path / "take.csv"
    write_motive(a_take(), path, poses(50))
    lines = _lines(path)
    lines[2] = ",".join(lines[2].split(",")[:5])  # the type line ends early: its markers are nameless
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=rf"^{path}: no marker 'shoulder' with Position X/Y/Z \(have none\)"):
        read_mocap(path)


@pytest.mark.hostile("motion-capture file")
def test_text_that_is_not_utf8_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "take.csv"
    write_generic(a_take(), path)
    path.write_bytes(path.read_bytes().replace(b"wrist_x", b"wrist_\xe9"))
    with pytest.raises(InputError, match=rf"^{path}: not UTF-8 text \(byte \d+ cannot be read\); export the take "
                                         "again as CSV$"):
        read_mocap(path)


def test_a_whole_take_still_reads(tmp_path: Path) -> None:
    path = tmp_path / "take.csv"
    write_motive(a_take(), path, poses(50))
    assert np.isfinite(read_mocap(path).markers["elbow"]).all()
