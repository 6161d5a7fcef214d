"""Motion-capture files: both layouts round-trip through the board frame; bad files say what to fix."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from imureach.data.schema import MARKERS
from imureach.errors import InputError
from imureach.record.mocap import MarkerNames, MocapTake, generic_columns, read_mocap, write_generic, write_motive

BOARD_POSE = np.array([0.9238795, 0.3826834, 0.0, 0.0, 0.4, 1.2, -1.5])  # 45 deg about x, then shifted


def a_take(frames: int = 50, rate: float = 120.0) -> MocapTake:
    rng = np.random.default_rng(3)
    time_s = np.arange(frames) / rate
    markers = {m: rng.uniform(-0.3, 0.3, (frames, 3)) for m in MARKERS}
    markers["wrist"][7:9] = np.nan  # occluded
    return MocapTake(time_s, markers, "take.csv", start_unix_s=1.8e9 + 0.123)


def poses(frames: int) -> np.ndarray:
    return np.tile(BOARD_POSE, (frames, 1))


@pytest.mark.parametrize("units", ["Meters", "Millimeters"])
def test_motive_export_round_trips_into_the_board_frame(tmp_path: Path, units: str) -> None:
    take = a_take()
    write_motive(take, tmp_path / "take.csv", poses(50), units=units)
    back = read_mocap(tmp_path / "take.csv")
    np.testing.assert_allclose(back.time_s, take.time_s, atol=1e-6)
    for name in MARKERS:
        np.testing.assert_allclose(back.markers[name], take.markers[name], atol=2e-5)  # 6 decimals in the file
    assert np.isnan(back.markers["wrist"][7:9]).all()
    assert abs(back.start_unix_s - take.start_unix_s) < 1e-3  # Motive writes milliseconds
    assert back.rate_hz == pytest.approx(120.0, rel=1e-4)


def test_generic_layout_round_trips_in_either_frame(tmp_path: Path) -> None:
    take = a_take()
    for pose in (None, poses(50)):
        write_generic(take, tmp_path / "take.csv", pose)
        back = read_mocap(tmp_path / "take.csv")
        for name in MARKERS:
            np.testing.assert_allclose(back.markers[name], take.markers[name], atol=2e-6)


def test_motive_names_may_be_qualified_and_renamed(tmp_path: Path) -> None:
    take = a_take()
    names = MarkerNames(shoulder="Skeleton:LSHO", elbow="Skeleton:LELB", wrist="Skeleton:LWRA", board_body="table")
    write_motive(take, tmp_path / "take.csv", poses(50), names)
    back = read_mocap(tmp_path / "take.csv", MarkerNames.parse("shoulder=LSHO,elbow=LELB,wrist=LWRA", "table"))
    np.testing.assert_allclose(back.markers["elbow"], take.markers["elbow"], atol=2e-5)


@pytest.mark.hostile("motion-capture file")
def test_bad_files_name_the_fix(tmp_path: Path) -> None:
    path = tmp_path / "take.csv"
    write_motive(a_take(), path, poses(50))
    with pytest.raises(ValueError, match=r"no marker 'LWRA' with Position X/Y/Z \(have elbow, shoulder, wrist\); "
                                         r"name it with --markers or --board-body"):
        read_mocap(path, MarkerNames(wrist="LWRA"))
    path.write_text(path.read_text().replace("Quaternion", "XYZ", 1))
    with pytest.raises(ValueError, match=r"rotations are 'XYZ'; export again with Rotation Type 'Quaternion'"):
        read_mocap(path)
    path.write_text("time_s,wrist_x,wrist_y,wrist_z\n0,0,0,0\n")
    with pytest.raises(ValueError, match=r"columns shoulder_x, shoulder_y, shoulder_z, elbow_x, elbow_y, elbow_z "
                                         r"missing; the generic layout is time_s,shoulder_x"):
        read_mocap(path)
    take = a_take()
    write_generic(MocapTake(take.time_s, {m: p * 1000 for m, p in take.markers.items()}, "mm"), path)
    with pytest.raises(ValueError, match=r"the generic layout is in metres \(convert from millimetres by dividing "
                                         r"by 1000\)"):
        read_mocap(path)
    with pytest.raises(ValueError, match=r"--markers: 'hand=LWRA' is not MARKER=NAME"):
        MarkerNames.parse("hand=LWRA")
    with pytest.raises(FileNotFoundError, match="motion-capture file .*nothing.csv not found"):
        read_mocap(tmp_path / "nothing.csv")


def test_a_hand_written_motive_export_lands_in_the_board_frame(tmp_path: Path) -> None:
    # the board rigid body turned -90 deg about Motive's X (so board z is the lab's Y, up) at (1, 2, 3) mm;
    # a marker at lab (1, 2 + 100, 3 - 50) mm is 100 mm above the board centre and 50 mm into the board
    q = np.sqrt(0.5)
    lines = ["Format Version,1.23,Take Name,t,Export Frame Rate,120,Capture Start Time,2026-12-14 07.12.03.511 PM,"
             "Rotation Type,Quaternion,Length Units,Millimeters",
             "",
             ",,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Marker,Marker,Marker,"
             "Marker,Marker,Marker,Marker,Marker,Marker",
             ",,board,board,board,board,board,board,board,shoulder,shoulder,shoulder,elbow,elbow,elbow,wrist,wrist,wrist",
             ",,1,1,1,1,1,1,1,2,2,2,3,3,3,4,4,4",
             ",,Rotation,Rotation,Rotation,Rotation,Position,Position,Position" + ",Position" * 9,
             "Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,X,Y,Z,X,Y,Z,X,Y,Z"]
    for frame in range(3):
        lines.append(f"{frame},{frame / 120:.6f},{-q},0,0,{q},1,2,3,1,2,3,1,2,3,1,102,-47")
    (tmp_path / "take.csv").write_text("\n".join(lines) + "\n")
    take = read_mocap(tmp_path / "take.csv")
    np.testing.assert_allclose(take.markers["wrist"], [[0.0, 0.05, 0.1]] * 3, atol=1e-9)
    np.testing.assert_allclose(take.markers["elbow"], [[0.0, 0.0, 0.0]] * 3, atol=1e-9)


@pytest.mark.hostile("motion-capture file")
def test_a_partial_board_pose_is_refused(tmp_path: Path) -> None:
    (tmp_path / "take.csv").write_text(",".join(generic_columns()) + ",board_qw,board_x\n" + "0," * 11 + "0\n")
    with pytest.raises(ValueError, match=r"board pose columns board_qx, board_qy, board_qz, board_y, board_z missing"):
        read_mocap(tmp_path / "take.csv")


def _take_with_torso() -> MocapTake:
    rng = np.random.default_rng(4)
    take = a_take()
    quats = rng.normal(size=(len(take.time_s), 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    quats[3] = np.nan  # unseen in one frame
    return dataclasses.replace(take, torso_quat=quats)


@pytest.mark.parametrize("layout", ["motive", "generic-lab", "generic-board"])
def test_the_torso_rigid_body_round_trips_into_the_board_frame(tmp_path: Path, layout: str) -> None:
    take, path = _take_with_torso(), tmp_path / "take.csv"
    pose = poses(len(take.time_s))
    if layout == "motive":
        write_motive(take, path, pose)
    else:
        write_generic(take, path, pose if layout == "generic-lab" else None)
    back = read_mocap(path)
    assert np.isnan(back.torso_quat[3]).all()
    seen = np.arange(len(take.time_s)) != 3
    dot = np.abs(np.sum(back.torso_quat[seen] * take.torso_quat[seen], axis=1))
    np.testing.assert_allclose(dot, 1.0, atol=1e-5)  # the same rotations (q or -q), written to 6 decimals
    assert read_mocap(_written_without_torso(take, tmp_path, layout, pose)).torso_quat is None


def _written_without_torso(take: MocapTake, tmp_path: Path, layout: str, pose: np.ndarray) -> Path:
    path = tmp_path / "plain.csv"
    plain = dataclasses.replace(take, torso_quat=None)
    if layout == "motive":
        write_motive(plain, path, pose)
    else:
        write_generic(plain, path, pose if layout == "generic-lab" else None)
    return path


def test_a_partial_torso_rotation_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "take.csv"
    write_generic(_take_with_torso(), path)
    text = path.read_text().replace("torso_qz", "torso_q_z")
    path.write_text(text)
    with pytest.raises(InputError, match="torso rotation columns torso_qz missing"):
        read_mocap(path)
