"""A target checkpoint records the board of its training data (the stream names cells on it);
one written before the board was recorded falls back to the default board."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from imureach.config import to_dict
from imureach.data.board import Board
from imureach.data.dataset import Dataset
from imureach.models.checkpoint import META_FILE, CheckpointError, load_checkpoint
from imureach.stream.predictor import PredictorConfig, StreamingPredictor


@pytest.fixture()
def target_copy(saved_target_dir: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(saved_target_dir, tmp_path / "target"))


def edit_meta(folder: Path, change) -> None:
    meta = json.loads((folder / META_FILE).read_text())
    change(meta)
    (folder / META_FILE).write_text(json.dumps(meta))


def test_the_board_of_the_training_data_is_saved_and_loaded(target_copy: Path,
                                                            written_dataset: Dataset) -> None:
    meta = json.loads((target_copy / META_FILE).read_text())
    assert meta["board"] == to_dict(written_dataset.meta.board)
    assert "board" not in json.loads((target_copy / "wrist" / META_FILE).read_text())  # a wrist model names no cell
    assert load_checkpoint(target_copy).board == written_dataset.meta.board


def test_a_checkpoint_without_a_board_streams_on_the_default_board(target_copy: Path) -> None:
    edit_meta(target_copy, lambda meta: meta.pop("board"))
    checkpoint = load_checkpoint(target_copy)  # the board is outside model_hash: still trusted
    assert checkpoint.board is None
    assert StreamingPredictor(checkpoint, PredictorConfig(onset="none")).board == Board()


@pytest.mark.parametrize(("board", "problem"), [
    ([7, 6], "board: expected an object, got list"),
    ({"columns": 7, "rows": 6, "cell_size_m": "wide"}, "board.cell_size_m: expected a number, got 'wide'"),
    ({"columns": 7, "rows": 6, "cell_size_m": -0.1}, "board: board.cell_size_m must be positive, got -0.1"),
    ({"columns": 7, "rows": 6, "cells": 42}, "board: unknown key(s) ['cells']"),
])
def test_a_damaged_board_is_refused_naming_it(target_copy: Path, board, problem: str) -> None:
    edit_meta(target_copy, lambda meta: meta.update(board=board))
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(target_copy)
    assert f"{target_copy / META_FILE} {problem}" in str(error.value)
    assert str(error.value).endswith("; restore the checkpoint or retrain")
