"""`imureach record` against the simulated band on a real pseudo-terminal, then `imureach import
mocap` of what the simulated motion capture exported, then training on the result: as a lab would."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from imureach.cli import main
from imureach.data.dataset import read_dataset
from imureach.record.plan import read_plan
from imureach.train.wrist import train_wrist
from tests.trained_models import TINY_WRIST, TINY_WRIST_TRAIN

CELLS = "A0,G5"


# `imureach ARGS` as a terminal runs it in the foreground, Ctrl-C raising KeyboardInterrupt: a suite
# started as a background job (`nohup ... &`) has SIGINT ignored, which a child would inherit and
# Python would then leave ignored
AS_FROM_A_TERMINAL = ("import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
                      "from imureach.cli import run; run()")


def imureach(*args: str) -> subprocess.Popen:
    """`imureach ARGS` as a process (``args[0]`` the command's name), Ctrl-C as from a terminal."""
    return subprocess.Popen([sys.executable, "-c", AS_FROM_A_TERMINAL, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def finished(process: subprocess.Popen, timeout_s: float) -> str:
    try:
        output, _ = process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGINT)
        output, _ = process.communicate(timeout=10)
        pytest.fail(f"{process.args[3]} did not finish in {timeout_s} s:\n{output}")
    return output


@pytest.mark.slow
def test_record_import_and_train_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    rec, link, take, truth = tmp_path / "rec", tmp_path / "band", tmp_path / "take.csv", tmp_path / "truth.jsonl"
    assert main(["record", "--out", str(tmp_path / "plan"), "--write-plan", "--cells", CELLS, "--repeats", "1",
                 "--blocks", "2", "--seed", "3"]) == 0
    plan = tmp_path / "plan" / "plan.json"
    # 0.8 s rests: each prompt (an episode's end, 1.7 s after its onset) still comes some 1.5 s before
    # the next reach starts, the first one over 1 s before: several times the 0.3 s countdown
    device = imureach("device", "simulate", "--protocol", "framed", "--link", str(link), "--plan", str(plan),
                      "--rest", "0.8", "--mocap", str(take), "--truth", str(truth))
    assert "simulated device on" in device.stdout.readline()
    recorder = imureach("record", "--source", f"serial:{link}", "--out", str(rec), "--plan", str(plan), "--yes",
                        "--countdown", "0.3", "--participant", "p1", "--upper-arm", "0.29", "--forearm", "0.285")
    finished(device, 60.0)
    log = finished(recorder, 20.0)
    assert recorder.returncode == 0, log
    assert "4 episodes recorded this run, 0 to go; 0 samples lost, 0 reconnects, 0 early starts, 0 prompts repeated" \
        in log

    assert main(["record", "--out", str(rec), "--resume", "--source", f"serial:{link}"]) == 2
    assert "nothing left to record: all 4 prompts" in capsys.readouterr().err
    assert main(["import", "mocap", str(rec), "--mocap", str(take), "--out", str(tmp_path / "ds")]) == 0
    out = capsys.readouterr().out
    assert "take.csv: clock aligned on" in out and "episodes: 4 (train 4)" in out
    dataset = read_dataset(tmp_path / "ds")
    reaches = [json.loads(line) for line in truth.read_text().splitlines()]
    cells = list(dataset.episodes().target_cell)
    assert cells == [p.cell for p in read_plan(plan)] == [r["target_cell"] for r in reaches]
    targets = dataset.frames(("target_x", "target_y", "target_z"))[:, 0]
    np.testing.assert_allclose(targets, [r["final_wrist_m"] for r in reaches], atol=3e-3)
    assert list(dataset.episodes().session) == [0] * 2 + [1] * 2  # the blocks, re-donned in between

    torch.manual_seed(0)  # and it trains: validation on the other block
    checkpoint = train_wrist(dataset, TINY_WRIST, TINY_WRIST_TRAIN, progress=False)
    errors = [epoch["train_mm"] for epoch in checkpoint.history]
    assert len(errors) == 2 and errors[-1] < errors[0]


def test_record_refuses_what_it_cannot_do(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["record", "--out", str(tmp_path / "r"), "--source", "usb"]) == 2
    assert "--source 'usb': use serial:PORT (e.g. serial:/dev/ttyACM0)" in capsys.readouterr().err
    assert main(["record", "--out", str(tmp_path / "r"), "--cells", "A0,Z9", "--write-plan"]) == 2
    assert "cell 'Z9' is outside the 7x6 board" in capsys.readouterr().err
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "recording.json").write_text("{}")
    assert main(["record", "--out", str(tmp_path / "r"), "--source", "serial:/dev/null"]) == 2
    assert "already holds a recording; continue it with --resume or choose another --out" in capsys.readouterr().err
    assert main(["import", "mocap", str(tmp_path / "none"), "--mocap", str(tmp_path / "t.csv"),
                 "--out", str(tmp_path / "ds")]) == 2
    assert "motion-capture file" in capsys.readouterr().err


@pytest.mark.hostile("output over existing files", data=True)
def test_record_never_writes_into_a_dataset(small_dataset_dir: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    before = {f.name: f.read_bytes() for f in small_dataset_dir.iterdir()}
    assert main(["record", "--out", str(small_dataset_dir), "--source", "serial:/dev/null"]) == 2
    assert capsys.readouterr().err == (f"imureach: error: {small_dataset_dir}: holds a dataset (dataset.json), not a "
                                       "recording; record would write into it: choose another --out (a new or empty "
                                       "folder, or a recording)\n")
    assert {f.name: f.read_bytes() for f in small_dataset_dir.iterdir()} == before


def test_a_band_that_never_answers_leaves_no_recording(tmp_path: Path) -> None:
    # a port that never sends a sample: the recorder waits, is stopped, and writes nothing
    recorder = imureach("record", "--source", f"serial:{tmp_path / 'no-band'}", "--out", str(tmp_path / "rec"))
    assert recorder.stdout.readline().startswith("waiting for the band on serial:")
    for _ in range(3):  # Ctrl-C, again if need be: after the end-to-end test a first one was seen lost (rarely)
        recorder.send_signal(signal.SIGINT)
        try:
            output, _ = recorder.communicate(timeout=10)
            break
        except subprocess.TimeoutExpired:
            continue
    else:
        recorder.kill()
        pytest.fail(f"the recorder did not stop on Ctrl-C; it printed:\n{recorder.communicate()[0]}")
    assert recorder.returncode == 1, output
    assert "nothing recorded: no sample came from serial:" in output and not (tmp_path / "rec").exists()
