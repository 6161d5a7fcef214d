"""`imureach import mocap` refuses what it cannot label truthfully, says how it set the clock, and
never touches `--out` unless the whole dataset is valid."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from imureach.cli import main
from imureach.data.schema import MARKER_COLUMNS
from imureach.record.build import build_dataset
from imureach.record.mocap import MocapTake, write_generic, write_motive
from imureach.record.recording import read_recording
from imureach.sim.band import DeviceConfig
from imureach.sim.mocap import BOARD_IN_LAB_WXYZ, BOARD_ORIGIN_IN_LAB_M, MocapExportConfig
from tests.record.sessions import simulate_session

OTHER_CELLS = ["B1", "E3", "A5", "G0", "C2", "F4"]


def motive_file(take: MocapTake, path: Path) -> Path:
    """``take`` as Motive exports it: lab frame, the board a rigid body, its Capture Start Time."""
    write_motive(take, path, np.tile(np.concatenate([BOARD_IN_LAB_WXYZ, BOARD_ORIGIN_IN_LAB_M]), (len(take.time_s), 1)))
    return path


def other_session_take(tmp_path: Path, rest_s: float) -> MocapTake:
    """The take of another session (other reaches, seeds and pace), 200 s after this one's."""
    other = simulate_session(OTHER_CELLS, tmp_path, device=DeviceConfig(seed=8, rest_s=rest_s),
                             mocap=MocapExportConfig(path=tmp_path / "other.csv", seed=8))
    return dataclasses.replace(other.take, start_unix_s=other.take.start_unix_s + 200.0)


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def rewrite_parts(folder: Path, change) -> None:
    """Replace each stream part's table by ``change(number, table)``."""
    for number, path in enumerate(sorted((folder / "stream").glob("part-*.parquet"))):
        pq.write_table(change(number, pq.read_table(path)), path)


# --- item: the wrong take -------------------------------------------------------------------


@pytest.mark.hostile("wrong motion-capture take")
def test_a_take_of_another_session_is_refused_by_its_start_time(recorded: Path, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture) -> None:
    take = other_session_take(tmp_path, rest_s=1.0)
    # its motion alone passes the coarse search, and would have labelled episodes with it
    wrong, report = build_dataset(read_recording(recorded), [dataclasses.replace(take, start_unix_s=None)])
    assert wrong.n_episodes >= 3 and report.clocks[0]["correlation"] > 0.5
    # its Capture Start Time says it is not this session's
    assert main(["import", "mocap", str(recorded), "--mocap", str(motive_file(take, tmp_path / "other.csv")),
                 "--out", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("imureach: error: other.csv: its Capture Start Time is 2027-01-15 ")
    assert "and the recording started at 2027-01-15 " in err
    assert "but the take's motion lines up best 2" in err and " s earlier than its start time says, with a " \
        "correlation of only 0." in err
    assert "(that far off it needs 0.98; within 5 s of its start time: no overlap with the recording): most likely a " \
        "take of another session" in err
    assert "give the offset with --clock-offset SECONDS (Unix minus mocap time; 18000049" in err
    assert not (tmp_path / "ds").exists()


def test_a_take_whose_clock_is_far_off_lines_up_when_the_motion_is_unmistakable(recorded: Path, session) -> None:
    # this session's own take, written by a mocap computer whose clock was 200 s fast
    take = dataclasses.replace(session.take, start_unix_s=session.take.start_unix_s + 200.0)
    dataset, report = build_dataset(read_recording(recorded), [take])
    assert list(dataset.episodes().target_cell) == [t["cell"] for t in session.truth]
    clock = report.clocks[0]
    assert clock["start_error_s"] == pytest.approx(-200.35, abs=0.01) and clock["correlation"] > 0.98
    assert clock["offset_s"] == pytest.approx(float(session.true_unix(0.0)), abs=0.002)


@pytest.mark.hostile("wrong motion-capture take")
def test_a_take_none_of_whose_episodes_line_up_is_refused(recorded: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture) -> None:
    # no start time to go by (the generic layout): the coarse search passes (0.63), no episode does
    take = other_session_take(tmp_path, rest_s=1.6)
    write_generic(take, tmp_path / "other.csv")
    assert main(["import", "mocap", str(recorded), "--mocap", str(tmp_path / "other.csv"),
                 "--out", str(tmp_path / "ds")]) == 2
    err = capsys.readouterr().err
    assert "imureach: error: other.csv: none of the 5 episodes the take covers lines up on its own, although the " \
           "whole take correlates 0.63 at 18000050" in err
    assert "(each episode needs a clear peak of at least 0.5 within 80 ms of that): most likely a take of another " \
           "session or a wrong marker; check the take and --markers, or give the offset with --clock-offset" in err
    assert not (tmp_path / "ds").exists()


def test_the_clock_result_is_always_printed(recorded: Path, session, tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    take = motive_file(session.take, tmp_path / "take.csv")
    assert main(["import", "mocap", str(recorded), "--mocap", str(take), "--out", str(tmp_path / "ds")]) == 0
    out = capsys.readouterr().out
    # the simulated take's written start time is 0.35 s late; its clock starts 2 s before the band's
    # the last episode's own offset is measured up to the recording's end: an outlier, left out of the fit
    assert "take.csv: clock aligned on 5 of 6 episodes (6 lined up on their own): offset 1800004998.00" in out
    assert " s, Capture Start Time off by -0.35 s, drift +0.0 ppm, residual " in out
    assert main(["import", "mocap", str(recorded), "--mocap", str(take), "--out", str(tmp_path / "ds2"),
                 "--clock-offset", "1800004998.0"]) == 0
    assert "take.csv: clock offset 1800004998.000 s as given (--clock-offset), not searched" in capsys.readouterr().out


# --- item: validate before writing ---------------------------------------------------------------


@pytest.mark.hostile("damaged recording", data=True)
def test_an_invalid_recording_leaves_the_old_dataset_as_it_was(recorded: Path, session, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture) -> None:
    take, out = motive_file(session.take, tmp_path / "take.csv"), tmp_path / "ds"
    assert main(["import", "mocap", str(recorded), "--mocap", str(take), "--out", str(out)]) == 0
    before = snapshot(out)
    in_g = tmp_path / "rec-g"  # a band that sent g where the recording says m/s^2
    shutil.copytree(recorded, in_g)
    rewrite_parts(in_g, lambda _, table: pa.table({name: pc.divide(table.column(name), 9.80665) if "accel" in name
                                                   else table.column(name) for name in table.column_names}))
    capsys.readouterr()
    for extra in (["--overwrite"], []):
        assert main(["import", "mocap", str(in_g), "--mocap", str(take), "--out", str(out), *extra]) == 2
        err = capsys.readouterr().err
        if extra:
            assert "wrist_accel median magnitude is 0.99" in err or "wrist_accel median magnitude is 1" in err, err
            assert "expected about 9.81 m/s^2 (looks like g: multiply by 9.80665); the imported dataset would not " \
                   "be readable, so nothing was written" in err
        assert snapshot(out) == before
    assert main(["import", "mocap", str(in_g), "--mocap", str(take), "--out", str(tmp_path / "new")]) == 2
    assert not (tmp_path / "new").exists() and not list(tmp_path.glob(".new*"))


# --- item: a recording killed right after an episode ------------------------------------------------


@pytest.mark.hostile("kill mid-recording")
def test_an_episode_at_the_recordings_edge_is_moved_inside_it(recorded: Path, session, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture) -> None:
    full, _ = build_dataset(read_recording(recorded), [session.take])
    starts = [w["start_counter"] for w in full.meta.source["windows"]]
    first_episode = read_recording(recorded).episodes()[0]["start_counter"]
    assert starts[0] < first_episode  # the mocap anchor starts the first episode before the recorder did
    edge = tmp_path / "rec"
    shutil.copytree(recorded, edge)
    last_part = len(list((edge / "stream").glob("part-*.parquet"))) - 1

    def cut(number: int, table: pa.Table) -> pa.Table:
        # the recording starts at the recorder's first window, and ends 2 samples short of the
        # window the anchor wants for the last episode: what a kill -9 right after it can leave
        if number == 0:
            return table.slice(first_episode)
        return table.filter(pc.less_equal(table.column("counter"), starts[-1] + 117))

    rewrite_parts(edge, lambda number, table: cut(number, table) if number in (0, last_part) else table)
    dataset, report = build_dataset(read_recording(edge), [session.take])
    assert report.rejected == [] and dataset.n_episodes == 6
    assert report.moved == [{"episode": "prompt 0 (A0)", "samples": first_episode - starts[0]},
                            {"episode": "prompt 5 (F1)", "samples": -2}]
    assert dataset.meta.source["moved"] == report.moved
    moved = [w["start_counter"] for w in dataset.meta.source["windows"]]
    assert moved == [first_episode, *starts[1:5], starts[-1] - 2]
    expected = np.stack([session.markers_m[s:s + 120] for s in moved])  # labelled at the moved windows
    assert np.abs(dataset.frames(MARKER_COLUMNS) - expected).max() < 0.01
    take = motive_file(session.take, tmp_path / "take.csv")
    assert main(["import", "mocap", str(edge), "--mocap", str(take), "--out", str(tmp_path / "ds")]) == 0
    err = capsys.readouterr().err
    assert f"prompt 0 (A0): its window starts before the recording's first sample: moved " \
           f"{first_episode - starts[0]} samples later, the motion is still covered" in err
    assert "prompt 5 (F1): its window ends after the recording's last sample (stopped right after it?): moved 2 " \
           "samples earlier, the motion is still covered" in err


@pytest.mark.hostile("kill mid-recording")
def test_an_episode_far_outside_the_recording_is_still_left_out(recorded: Path, session, tmp_path: Path) -> None:
    edge = tmp_path / "rec"
    shutil.copytree(recorded, edge)
    last_part = len(list((edge / "stream").glob("part-*.parquet"))) - 1
    rewrite_parts(edge, lambda number, table: table.slice(0, table.num_rows - 40) if number == last_part else table)
    _, report = build_dataset(read_recording(edge), [session.take])
    assert report.rejected == [{"episode": "prompt 5 (F1)",
                                "reason": "40 of its 120 samples were lost on the link or not recorded"}]
    assert report.moved == []


@pytest.mark.hostile("damaged recording")
def test_an_infinite_sample_leaves_its_episode_out(recorded: Path, session, tmp_path: Path) -> None:
    broken = tmp_path / "rec"
    shutil.copytree(recorded, broken)

    def spoil(number: int, table: pa.Table) -> pa.Table:
        if number != 1:  # the second episode's part: it ends with that episode's window
            return table
        accel = table.column("wrist_accel_x").to_numpy().copy()
        accel[-60] = np.inf
        return table.set_column(table.column_names.index("wrist_accel_x"), "wrist_accel_x", pa.array(accel))

    rewrite_parts(broken, spoil)
    dataset, report = build_dataset(read_recording(broken), [session.take])
    assert report.rejected == [{"episode": "prompt 1 (C3)",
                                "reason": "the device sent no value (or an infinite one) for some channels"}]
    assert dataset.n_episodes == 5
