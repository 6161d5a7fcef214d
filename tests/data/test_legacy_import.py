"""Import of the original lab's per-episode pickles: round trip, board frame, refusals."""

from __future__ import annotations

import contextlib
import io
import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imureach.cli import main
from imureach.data.dataset import Dataset, read_dataset
from imureach.data.errors import DatasetError
from imureach.data.legacy import LegacyImportConfig, import_legacy
from imureach.data.legacy_units import LegacyUnits
from imureach.data.safe_pickle import UnsafePickleError, load_data_pickle
from imureach.data.schema import IMU_CHANNELS

MOCAP_ROTATION = Rotation.from_euler("xyz", [-90.0, 0.0, 20.0], degrees=True)  # a y-up system, turned
BOARD_IN_MOCAP = np.array([1.2, 0.8, -0.4])


def to_mocap(points_board: np.ndarray) -> np.ndarray:
    return MOCAP_ROTATION.apply(points_board.reshape(-1, 3)).reshape(points_board.shape) + BOARD_IN_MOCAP


def write_legacy_folder(dataset: Dataset, folder: Path, rotate: bool = True, protocol: int = 4,
                        every: int = 1) -> None:
    """The original layout, from a dataset: raw units deg/s, g, mG; positions in a mocap frame.
    ``every``: only every so many episodes of each split (the first, then each ``every``-th)."""
    raw = 1.0 / LegacyUnits().to_si()
    for split, name in (("train", "TRAIN"), ("test", "TEST")):
        (folder / name).mkdir(parents=True)
        imu = dataset.frames(IMU_CHANNELS, split).astype(np.float64) * raw
        index = dataset.episodes(split)
        for e in range(0, len(imu), every):
            markers = {}
            for body in ("shoulder", "elbow", "wrist"):
                board = dataset.frames(tuple(f"{body}_{a}" for a in "xyz"), split)[e].astype(np.float64)
                positions = to_mocap(board) if rotate else board + BOARD_IN_MOCAP
                markers[f"{body}_position"] = [tuple(p) for p in positions]
                markers[f"{body}_rotation"] = [(0.0, 0.0, 0.0)] * len(board)
            markers["matrix_position"] = [tuple(BOARD_IN_MOCAP)] * imu.shape[1]
            markers["matrix_rotation"] = [(0.0, 0.0, 0.0)] * imu.shape[1]
            cell = index.target_cell[e]
            path = folder / name / f"{index.episode_index[e]:04d}_('{cell[0]}', {cell[1:]}).pkl"
            path.write_bytes(pickle.dumps({"imu_data": imu[e].T.copy(), "marker_data": markers}, protocol=protocol))


@pytest.fixture(scope="module")
def legacy_folder(written_dataset: Dataset, tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("legacy") / "recordings"
    write_legacy_folder(written_dataset, folder)
    return folder


@pytest.fixture(scope="module")
def imported(legacy_folder: Path) -> Dataset:
    """``legacy_folder`` imported with the defaults (the board fitted from the cells), once: the
    tests that use it only read it."""
    return import_legacy(legacy_folder)


@pytest.fixture(scope="module")
def cli_import(legacy_folder: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[int, str, Path]:
    """``imureach import legacy`` of ``legacy_folder``, once: its exit code, its stdout and the
    dataset it wrote (tests that change a dataset work on a copy)."""
    out = tmp_path_factory.mktemp("cli-import") / "ds"
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(["import", "legacy", str(legacy_folder), "--out", str(out)])
    return code, stdout.getvalue(), out


def test_round_trip_of_signals_and_labels(written_dataset: Dataset, imported: Dataset) -> None:
    for split in ("train", "test"):
        np.testing.assert_allclose(imported.frames(IMU_CHANNELS, split), written_dataset.frames(IMU_CHANNELS, split),
                                   rtol=1e-5, atol=1e-4)
        assert list(imported.episodes(split).target_cell) == list(written_dataset.episodes(split).target_cell)
    assert imported.meta.splits == written_dataset.meta.splits
    final = imported.frames(("wrist_x", "wrist_y", "wrist_z"))[:, -1]
    np.testing.assert_allclose(imported.frames(("target_x", "target_y", "target_z"))[:, 0], final, atol=1e-6)


def test_the_board_frame_is_recovered_from_the_cells(written_dataset: Dataset, imported: Dataset) -> None:
    fit = np.array(imported.meta.source["board_fit"]["rotation"])
    angle_deg = np.degrees((Rotation.from_matrix(fit) * MOCAP_ROTATION).magnitude())
    assert angle_deg < 2.0  # the fitted rotation undoes the motion-capture system's
    wrist, original = (d.frames(("wrist_x", "wrist_y", "wrist_z")) for d in (imported, written_dataset))
    assert np.abs(wrist - original).max() < 0.06  # within the hand's offset from the cell centres
    assert imported.meta.source["board_fit"]["rms_m"] < 0.03


def test_without_the_fit_markers_are_relative_to_the_board(written_dataset: Dataset, tmp_path: Path) -> None:
    # every 6th episode of each split (14 train, 7 test): protocol 2 spells each of the markers' numpy
    # scalars out in two calls, which the data-only unpickler reads slowly, and each episode is one more
    # instance of the same subtraction
    every = 6
    write_legacy_folder(written_dataset, tmp_path / "plain", rotate=False, protocol=2, every=every)
    imported = import_legacy(tmp_path / "plain", LegacyImportConfig(board_fit="none"))
    assert imported.meta.splits == {"train": 14, "test": 7}
    for body in ("shoulder", "elbow", "wrist"):
        names = tuple(f"{body}_{a}" for a in "xyz")
        expected = np.concatenate([written_dataset.frames(names, split)[::every] for split in ("train", "test")])
        np.testing.assert_allclose(imported.frames(names), expected, atol=1e-6)


def test_cli_import_writes_a_dataset(cli_import: tuple[int, str, Path]) -> None:
    code, out, folder = cli_import
    assert code == 0
    assert "RMS residual" in out
    dataset = read_dataset(folder)
    assert dataset.meta.source["kind"] == "legacy-import" and len(set(dataset.episodes("train").session)) == 2


class _Payload:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.mark.hostile("legacy folder")
def test_a_malicious_pickle_is_refused_without_running_it(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    path = tmp_path / "TRAIN" / "('A', 0).pkl"
    path.parent.mkdir()
    path.write_bytes(pickle.dumps({"imu_data": _Payload(marker), "marker_data": {}}))
    with pytest.raises(UnsafePickleError) as error:
        import_legacy(tmp_path)
    assert f"{path}: refusing to load posix.system" in str(error.value)
    assert not marker.exists()


def test_data_pickles_load(tmp_path: Path) -> None:
    data = {"a": [1, 2.5, "x", (None, True)], "b": np.arange(6, dtype=np.float32).reshape(2, 3),
            "c": np.float64(3.5), "d": {1, 2}, "e": np.array(["s", "t"])}
    for protocol in range(2, 6):
        path = tmp_path / f"p{protocol}.pkl"
        path.write_bytes(pickle.dumps(data, protocol=protocol))
        loaded = load_data_pickle(path)
        np.testing.assert_array_equal(loaded["b"], data["b"])
        assert loaded["a"] == data["a"] and loaded["c"] == 3.5 and loaded["d"] == {1, 2}


@pytest.mark.hostile("legacy folder")
def test_bad_files_name_the_problem(legacy_folder: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad"
    (bad / "TRAIN").mkdir(parents=True)
    (bad / "TRAIN" / "episode.pkl").write_bytes(pickle.dumps({"imu_data": np.zeros((18, 4)), "marker_data": {}}))
    with pytest.raises(DatasetError, match=r"marker_data lacks \['shoulder_position'"):
        import_legacy(bad)
    (bad / "TRAIN" / "episode.pkl").write_bytes(pickle.dumps({"imu_data": np.zeros((17, 4)), "marker_data": {}}))
    with pytest.raises(DatasetError, match=r"imu_data has shape \(17, 4\), expected \(18, T\)"):
        import_legacy(bad)
    with pytest.raises(DatasetError, match="not a folder; expected the original recordings' folder"):
        import_legacy(tmp_path / "missing")
    (bad / "TRAIN" / "episode.pkl").unlink()
    good = next((legacy_folder / "TRAIN").iterdir())
    (bad / "TRAIN" / "episode.pkl").write_bytes(good.read_bytes())
    with pytest.raises(DatasetError,
                       match=r"episode.pkl: no target cell in the file name; expected e.g. \"\('A', 0\)\""):
        import_legacy(bad)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.hostile("legacy folder", data=True)
def test_an_invalid_folder_leaves_the_old_dataset_as_it_was(legacy_folder: Path, cli_import: tuple[int, str, Path],
                                                            tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    code, _, imported_by_cli = cli_import
    assert code == 0
    out = tmp_path / "ds"
    shutil.copytree(imported_by_cli, out)  # the dataset `imureach import legacy` wrote, to be kept as it is
    before = _snapshot(out)
    capsys.readouterr()
    # the folder was recorded in g: declaring m/s^2 gives accelerations a tenth of gravity's
    assert main(["import", "legacy", str(legacy_folder), "--units", "deg/s,m/s^2,mG", "--out", str(out),
                 "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert "wrist_accel median magnitude is 1" in err or "wrist_accel median magnitude is 0.9" in err, err
    assert "expected about 9.81 m/s^2 (looks like g: multiply by 9.80665) (imu_data was read as gyro deg/s, accel " \
           "m/s^2, mag mG; if it holds other units, give them with --units GYRO,ACCEL,MAG); the imported dataset " \
           "would not be readable, so nothing was written" in err
    assert _snapshot(out) == before
    # a dropped sample in one file: that file is named, and nothing changes either
    broken = tmp_path / "broken"
    shutil.copytree(legacy_folder, broken)
    victim = sorted((broken / "TRAIN").iterdir())[2]
    record = pickle.loads(victim.read_bytes())
    record["imu_data"][3, 5] = np.nan
    victim.write_bytes(pickle.dumps(record))
    for extra in (["--overwrite"], []):
        assert main(["import", "legacy", str(broken), "--out", str(out), *extra]) == 2
        assert _snapshot(out) == before
    assert f"imureach: error: {victim}: imu_data holds 1 NaN or infinite values (first at row 3 (wrist_accel_x), " \
           "frame 5); repair the episode or move its file out of the folder" in capsys.readouterr().err
    assert main(["import", "legacy", str(broken), "--out", str(tmp_path / "new")]) == 2
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("record, message", [
    ({"imu_data": "abc", "marker_data": {}}, "imu_data is not an array of numbers (could not convert string"),
    ({"imu_data": [[1.0, 2.0], [3.0]], "marker_data": {}}, "imu_data is not an array of numbers (setting an array"),
    ({"imu_data": np.zeros((18, 4)), "marker_data": 5}, "marker_data is a int, expected a dict of rigid bodies"),
    ({"imu_data": np.zeros((18, 4)), "marker_data": dict.fromkeys(
        ("shoulder_position", "elbow_position", "wrist_position", "matrix_position"), "xyz")},
     "marker_data['matrix_position'] is not an array of numbers"),
])
@pytest.mark.hostile("legacy folder")
def test_contents_of_the_wrong_type_name_the_file(tmp_path: Path, record: dict, message: str) -> None:
    path = tmp_path / "TRAIN" / "0000_('A', 0).pkl"
    path.parent.mkdir()
    path.write_bytes(pickle.dumps(record))
    with pytest.raises(DatasetError) as error:
        import_legacy(tmp_path)
    assert str(error.value).startswith(f"{path}: {message}")
