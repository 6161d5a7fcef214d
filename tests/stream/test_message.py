"""The prediction message: its bytes on the wire (docs/streaming.md), and cells named on the board
of the model's training data, read from its checkpoint."""

from __future__ import annotations

import dataclasses
import json
import re
import types
from pathlib import Path

import numpy as np
import pytest
import torch

from imureach.cli import main
from imureach.data.board import Board
from imureach.data.dataset import read_dataset
from imureach.models.checkpoint import load_checkpoint, save_checkpoint
from imureach.models.target import TargetModelConfig
from imureach.stream import message as message_module
from imureach.stream.message import to_message
from imureach.stream.predictor import Prediction
from imureach.stream.wire import encode_json
from imureach.train.target import train_target
from tests.trained_models import TINY_TARGET_TRAIN

DOCS = Path(__file__).parents[2] / "docs" / "streaming.md"
SMALL_CELLS = Board(cell_size_m=0.05)  # the board is 0.35 m x 0.30 m


def prediction(**changes) -> Prediction:
    values = dict(received_s=12.0, seq=7, device_time_s=0.125, wrist_m=np.array([0.1, -0.2, 0.05], np.float32),
                  target_m=np.array([0.12, -0.05, 0.12], np.float32), reach=2, reach_samples=31, compute_s=0.0004321,
                  flags=frozenset({"moving"}))
    return Prediction(**{**values, **changes})


@pytest.fixture()
def fixed_clocks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(message_module, "time", types.SimpleNamespace(perf_counter=lambda: 12.5, time=lambda: 1.7e9))


def test_a_message_has_these_bytes_on_the_wire(fixed_clocks) -> None:
    message = to_message(prediction(), 60.0, 1 / 60, SMALL_CELLS)
    assert encode_json(message) == (
        b'{"schema":"imureach.prediction/3","seq":7,"device_time_s":0.125,"received_s":12.0,"published_s":12.5,'
        b'"unix_time_s":1700000000.0,"wrist_m":[0.1,-0.2,0.05],"target_m":[0.12,-0.05,0.12],"target_cell":"F5",'
        b'"reach":2,"reach_s":0.5,"compute_ms":0.4321,"flags":["moving","stale"],"stops":0,'
        b'"target_distribution":null,"target_sd_m":null}')


def test_the_documented_fields_are_the_message_s_in_order(fixed_clocks) -> None:
    text = DOCS.read_text()
    table = text[text.index("## The message"):text.index("**Status")]
    documented = re.findall(r"^\| `(\w+)` \|", table, flags=re.MULTILINE)
    assert documented == list(to_message(prediction(), 60.0, 1.0, Board()))


def test_the_cell_is_the_board_s_under_the_target(fixed_clocks) -> None:
    assert to_message(prediction(), 60.0, 1.0, Board())["target_cell"] == "E4"  # the default board's 0.10 m cells
    assert to_message(prediction(), 60.0, 1.0, SMALL_CELLS)["target_cell"] == "F5"
    off = prediction(target_m=np.array([0.2, 0.0, 0.0], np.float32))
    assert to_message(off, 60.0, 1.0, SMALL_CELLS)["target_cell"] is None  # beyond column G
    assert to_message(prediction(target_m=None), 60.0, 1.0, SMALL_CELLS)["target_cell"] is None


def test_a_model_trained_on_a_cell_size_dataset_names_its_cells_in_the_stream(tmp_path: Path) -> None:
    data, model, out = tmp_path / "big-cells", tmp_path / "target", tmp_path / "predictions.jsonl"
    assert main(["simulate", "--out", str(data), "--cell-size", "0.05", "--train-per-cell", "1", "--test-per-cell",
                 "1", "--train-sessions", "2", "--test-sessions", "1", "--seed", "3"]) == 0
    board = read_dataset(data).meta.board
    assert board == SMALL_CELLS
    torch.manual_seed(0)
    raw = TargetModelConfig(window=10, branches=2, rows=1, hidden_size=8, input="raw")  # no wrist model needed
    spread = dataclasses.replace(TINY_TARGET_TRAIN, epochs=10)  # its targets spread over the board (2: all in one cell)
    save_checkpoint(train_target(read_dataset(data), None, raw, spread, progress=False), model)
    assert load_checkpoint(model).board == board
    assert main(["stream", "--source", f"replay:{data}", "--model", str(model), "--onset", "none",
                 "--sink", f"jsonl:{out}"]) == 0
    messages = [json.loads(line) for line in out.read_text().splitlines()]
    targets = [m for m in messages if m["target_m"] is not None]
    assert len(targets) > 1000
    for m in targets:
        assert m["target_cell"] == (board.cell_at(m["target_m"][0], m["target_m"][2]) or None)
    default = Board()
    moved = [m for m in targets if m["target_cell"] != (default.cell_at(m["target_m"][0], m["target_m"][2]) or None)]
    assert len(moved) > len(targets) / 2  # the default board's 0.10 m cells would name these wrong
