"""Bad input on the command line: one line `imureach: error: ...` naming the file or option, exit
code 2, never a traceback; and every writing command told to write where it cannot says so."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest

from imureach.cli import main
from imureach.data.dataset import Dataset
from imureach.record.mocap import generic_columns
from tests.data.test_legacy_import import write_legacy_folder

TINY = ["--train-per-cell", "1", "--test-per-cell", "1", "--train-sessions", "2", "--test-sessions", "1"]


def one_error_line(capsys: pytest.CaptureFixture, argv: list[str], *parts: str) -> str:
    """Run ``argv``; it must exit 2 with one stderr line `imureach: error: ...` holding each of ``parts``."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.replace("\r", "\n").splitlines() if line.startswith("imureach")]
    assert len(lines) == 1 and lines[0].startswith("imureach: error: "), err
    assert "Traceback" not in err
    for part in parts:
        assert part in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def legacy_folder(written_dataset: Dataset, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("legacy-cli") / "recordings"
    write_legacy_folder(written_dataset, folder)
    return folder


def _one_bad_episode(tmp_path: Path, data: bytes) -> tuple[Path, Path]:
    folder = tmp_path / "recordings"
    (folder / "TRAIN").mkdir(parents=True)
    path = folder / "TRAIN" / "0000_('A', 0).pkl"
    path.write_bytes(data)
    return folder, path


class _Reduce:
    def __init__(self, func, args) -> None:
        self.reduced = (func, args)

    def __reduce__(self):
        return self.reduced


@pytest.mark.parametrize("data, message", [
    (pickle.dumps({"imu_data": [0.0] * 100, "marker_data": {}})[:-30], "not a readable pickle (UnpicklingError"),
    (b"garbage, not a pickle", "not a readable pickle ("),
    (b"", "not a readable pickle (EOFError: the file ends too early)"),
    (pickle.dumps({"imu_data": _Reduce(print, ("hi",))}), "refusing to load builtins.print"),
    (pickle.dumps({"imu_data": _Reduce(bytearray, (10**12,))}), "refusing bytearray, 1,000,000,000,000 bytes"),
])
@pytest.mark.hostile("hostile pickle")
def test_import_legacy_names_a_damaged_or_hostile_pickle(tmp_path, capsys, data: bytes, message: str) -> None:
    folder, path = _one_bad_episode(tmp_path, data)
    one_error_line(capsys, ["import", "legacy", str(folder), "--out", str(tmp_path / "ds")], f"{path}: ", message)
    assert not (tmp_path / "ds").exists()


@pytest.mark.hostile("implausible rate")
@pytest.mark.parametrize("rate", ["0", "inf", "-60", "nan"])
def test_record_refuses_a_rate_no_band_has(tmp_path, capsys, rate: str) -> None:
    one_error_line(capsys, ["record", "--rate", rate, "--write-plan", "--out", str(tmp_path / "rec")],
                   f"--rate is {float(rate)} (expected a finite rate in Hz from 1 to 10000, e.g. 60)")


@pytest.mark.hostile("implausible rate")
@pytest.mark.parametrize("rate", [0.0, float("inf"), 1e9])
def test_simulate_refuses_a_configured_rate_no_band_has(tmp_path, capsys, rate: float) -> None:
    assert main(["simulate", "--print-config"]) == 0
    config = json.loads(capsys.readouterr().out)
    config["protocol"]["sample_rate_hz"] = rate
    path = tmp_path / "config.json"
    path.write_text(json.dumps(config))
    one_error_line(capsys, ["simulate", "--config", str(path), "--out", str(tmp_path / "ds")],
                   f"{path}.protocol: sample_rate_hz is {rate}")


@pytest.mark.hostile("motion-capture file")
def test_import_mocap_names_a_header_without_frames(tmp_path, capsys) -> None:
    take = tmp_path / "take.csv"
    take.write_text(",".join(generic_columns()) + "\n")
    one_error_line(capsys, ["import", "mocap", str(tmp_path / "rec"), "--mocap", str(take), "--out",
                            str(tmp_path / "ds")], f"{take}: a header and no frames")


@pytest.mark.hostile("text that is not UTF-8")
@pytest.mark.parametrize("name", ["dataset", "config", "plan", "take"])
def test_text_that_is_not_utf8_names_the_file(small_dataset_dir, tmp_path, capsys, name: str) -> None:
    bad = b'{"plan": "\xff\xfe"}'
    if name == "dataset":
        folder = tmp_path / "ds"
        folder.mkdir()
        (folder / "episodes.parquet").write_bytes((small_dataset_dir / "episodes.parquet").read_bytes())
        path = folder / "dataset.json"
        path.write_bytes(bad)
        argv = ["data", "info", str(folder)]
    else:
        path = tmp_path / f"{name}.json"
        path.write_bytes(bad)
        argv = {"config": ["simulate", "--config", str(path), "--out", str(tmp_path / "out")],
                "plan": ["record", "--plan", str(path), "--write-plan", "--out", str(tmp_path / "rec")],
                "take": ["import", "mocap", str(tmp_path / "rec"), "--mocap", str(path), "--out",
                         str(tmp_path / "out")]}[name]
    one_error_line(capsys, argv, f"{path}: not UTF-8 text (byte 10 cannot be read)")


# --- outputs that cannot be written -------------------------------------------------------------
# Tests run as root, where permissions do not stop a write: the output's folder is a regular file.

WRITERS = {
    "simulate": lambda d, out: ["simulate", "--out", str(out), *TINY],
    "data plot episode": lambda d, out: ["data", "plot", str(d["data"]), "--episode", "1", "--out", f"{out}.png"],
    "data plot coverage": lambda d, out: ["data", "plot", str(d["data"]), "--coverage", "--out", f"{out}.png"],
    "import legacy": lambda d, out: ["import", "legacy", str(d["legacy"]), "--out", str(out)],
    "record plan": lambda d, out: ["record", "--write-plan", "--out", str(out)],
    "train wrist": lambda d, out: ["train", "wrist", "--data", str(d["data"]), "--out", str(out), "--hidden", "8",
                                   "--epochs", "1", "--no-curriculum", "--quiet"],
    "evaluate": lambda d, out: ["evaluate", "--data", str(d["data"]), "--model", str(d["target"]), "--out", str(out)],
    "baselines": lambda d, out: ["baselines", "--data", str(d["data"]), "--wrist", str(d["wrist"]), "--out", str(out)],
    "stream jsonl": lambda d, out: ["stream", "--source", f"replay:{d['data']}", "--model", str(d["target"]),
                                    "--sink", f"jsonl:{out}.jsonl", "--count", "5"],
    "device truth": lambda d, out: ["device", "simulate", "--truth", f"{out}.jsonl", "--reaches", "1", "--rest", "0",
                                    "--link", str(d["tmp"] / "link")],
    "tune": lambda d, out: ["tune", "--model", "wrist", "--trials", "1", "--data", str(d["data"]), "--out", str(out)],
    "reproduce": lambda d, out: ["reproduce", "--data", str(d["data"]), "--out", str(out)],
}


@pytest.mark.hostile("unwritable output")
@pytest.mark.parametrize("command", WRITERS)
def test_an_output_that_cannot_be_written_is_one_line(small_dataset_dir, saved_wrist_dir, saved_target_dir,
                                                      legacy_folder, tmp_path, capsys, command: str) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    inputs = {"data": small_dataset_dir, "wrist": saved_wrist_dir, "target": saved_target_dir,
              "legacy": legacy_folder, "tmp": tmp_path}
    line = one_error_line(capsys, WRITERS[command](inputs, blocker / "out"), str(blocker))
    assert blocker.read_text() == "not a folder"
    assert line == f"imureach: error: {blocker}: is a file where a folder is needed; choose another path"
