"""Recording a three-band device: the torso's readings go into the recording and the dataset built
from it (schema version 2), its short drop-outs filled, its long ones handled as asked; the arm's
episodes are those of the same session recorded with two bands."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from imureach.cli import main
from imureach.data.dataset import read_dataset
from imureach.data.schema import IMU_CHANNELS, TORSO_CHANNELS, TORSO_COLUMNS
from imureach.record.build import BuildConfig, build_dataset
from imureach.record.recording import read_recording
from imureach.sim.band import DeviceConfig
from imureach.stream.sample import ImuSample
from tests.record.sessions import CELLS, header_of, prompts_of, record, simulate_session
from tests.record.test_build import motive_file


@pytest.fixture(scope="module")
def torso_session(tmp_path_factory):
    return simulate_session(CELLS, tmp_path_factory.mktemp("take"), device=DeviceConfig(protocol="framed", torso=True))


def recorded_torso(folder: Path, samples: list[ImuSample]) -> Path:
    summary = record(folder, iter(samples), torso=True)
    assert (summary.recorded, summary.remaining) == (6, 0)
    return folder


def with_gap(samples: list[ImuSample], first: int, count: int) -> list[ImuSample]:
    """The torso band silent for ``count`` samples from ``first`` (its blocks NaN, as decoded)."""
    gap = np.full(9, np.nan, dtype=np.float32)
    return [dataclasses.replace(s, torso=gap) if first <= k < first + count else s for k, s in enumerate(samples)]


def window_torso(dataset, samples: list[ImuSample]) -> np.ndarray:
    """(E, T, 9) the samples' torso readings in each episode's window (one segment, no loss)."""
    stream = np.array([s.torso for s in samples])
    length = dataset.meta.episode_length
    return np.stack([stream[w["start_counter"]:w["start_counter"] + length] for w in dataset.meta.source["windows"]])


def test_a_three_band_session_gives_a_torso_dataset(torso_session, recorded: Path, session, tmp_path: Path) -> None:
    folder = recorded_torso(tmp_path / "rec", torso_session.samples)
    recording = read_recording(folder)
    header = json.loads((folder / "recording.json").read_text())
    assert recording.header.torso and header["channels"] == list(IMU_CHANNELS + TORSO_CHANNELS)
    stream = recording.segments()[0]
    np.testing.assert_array_equal(stream.torso, np.array([s.torso for s in torso_session.samples[:len(stream.torso)]]))

    dataset, report = build_dataset(recording, [torso_session.take])
    assert dataset.has_torso and dataset.meta.schema_version == 2 and report.torso_dropped is None
    np.testing.assert_array_equal(dataset.torso(), window_torso(dataset, torso_session.samples))
    two_band, _ = build_dataset(read_recording(recorded), [session.take])
    # the arm's episodes, windows and labels are the two-band session's, value for value
    assert dataset.table.drop_columns(sorted(TORSO_COLUMNS)).equals(two_band.table)
    assert dataset.meta.source["torso"] == {"kept": True, "max_gap_filled_s": 0.1, "gaps": "drop-band",
                                            "dropped": None, "rotation": "kept"}
    # the take's torso rigid body, resampled at the samples' times: the band's true rotation within 0.5 deg
    assert _largest_angle_deg(dataset.torso_quat(), window_rotation(dataset, torso_session.torso_quat)) < 0.5

    take, out = motive_file(torso_session.take, tmp_path / "take.csv"), tmp_path / "ds"
    assert main(["import", "mocap", str(folder), "--mocap", str(take), "--out", str(out)]) == 0
    written = read_dataset(out)
    assert written.has_torso and written.meta.schema_version == 2
    np.testing.assert_array_equal(written.torso(), window_torso(written, torso_session.samples))
    # through Motive's export (the lab's frame, a rigid body named torso) the same rotations
    assert _largest_angle_deg(written.torso_quat(), window_rotation(written, torso_session.torso_quat)) < 0.5


def window_rotation(dataset, rotation: np.ndarray) -> np.ndarray:
    """(E, T, 4) a per-sample (N, 4) rotation in each episode's window."""
    length = dataset.meta.episode_length
    return np.stack([rotation[w["start_counter"]:w["start_counter"] + length] for w in dataset.meta.source["windows"]])


def _largest_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The largest angle between two arrays of unit quaternions (q and -q alike), degrees."""
    dot = np.clip(np.abs(np.sum(a * b, axis=-1)), 0.0, 1.0)
    return float(np.degrees(2 * np.arccos(dot)).max())


def test_a_take_without_the_torso_or_hiding_it_leaves_its_rotation_out(torso_session, tmp_path: Path,
                                                                      capsys: pytest.CaptureFixture) -> None:
    folder = recorded_torso(tmp_path / "rec", torso_session.samples)
    untracked = dataclasses.replace(torso_session.take, torso_quat=None)
    dataset, report = build_dataset(read_recording(folder), [untracked])
    assert dataset.has_torso and report.torso_rotation is None and "rotation" not in dataset.meta.source["torso"]
    assert not set(TORSO_COLUMNS - set(TORSO_CHANNELS)) & set(dataset.table.column_names)
    hidden = torso_session.take.torso_quat.copy()
    start = np.searchsorted(torso_session.take.time_s, torso_session.take.time_s[0] + 4.0)
    hidden[start:start + 240] = np.nan  # 2 s at 120 Hz: in an episode, far longer than a marker's gap
    dataset, report = build_dataset(read_recording(folder), [dataclasses.replace(torso_session.take,
                                                                                  torso_quat=hidden)])
    assert dataset.has_torso and report.torso_rotation.startswith("the torso rigid body was hidden too long in 1 of 6")
    take = tmp_path / "take.csv"
    motive_file(dataclasses.replace(torso_session.take, torso_quat=None), take)
    assert main(["import", "mocap", str(folder), "--mocap", str(take), "--out", str(tmp_path / "ds"),
                 "--torso-body", "sternum"]) == 2
    assert "no rigid body 'sternum' with Rotation W/X/Y/Z" in capsys.readouterr().err


def test_a_two_band_recording_is_written_as_before(recorded: Path, session) -> None:
    header = json.loads((recorded / "recording.json").read_text())
    assert header["channels"] == list(IMU_CHANNELS) and not read_recording(recorded).header.torso
    part = pq.read_table(sorted((recorded / "stream").glob("part-*.parquet"))[0])
    assert part.column_names == ["segment", "counter", "host_unix_s", *IMU_CHANNELS]
    dataset, _ = build_dataset(read_recording(recorded), [session.take])
    assert not dataset.has_torso and dataset.meta.schema_version == 1 and "torso" not in dataset.meta.source


def test_a_short_torso_drop_out_is_filled_linearly(torso_session, tmp_path: Path) -> None:
    middle = torso_session.truth[0]["first"] + 40  # inside the first reach
    folder = recorded_torso(tmp_path / "rec", with_gap(torso_session.samples, middle, 4))  # 67 ms
    dataset, report = build_dataset(read_recording(folder), [torso_session.take])
    assert dataset.has_torso and report.torso_dropped is None
    start = dataset.meta.source["windows"][0]["start_counter"]
    before, after = torso_session.samples[middle - 1].torso, torso_session.samples[middle + 4].torso
    expected = before + (after - before) * (np.arange(1, 5) / 5)[:, None]
    np.testing.assert_allclose(dataset.torso()[0, middle - start:middle - start + 4], expected, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("missing, filled", [(6, True), (7, False)])
def test_drop_outs_of_up_to_a_tenth_of_a_second_are_filled(torso_session, tmp_path: Path, missing: int,
                                                           filled: bool) -> None:
    middle = torso_session.truth[2]["first"] + 30  # inside the third reach
    folder = recorded_torso(tmp_path / "rec", with_gap(torso_session.samples, middle, missing))
    dataset, report = build_dataset(read_recording(folder), [torso_session.take])
    assert dataset.has_torso == filled and (report.torso_dropped is None) == filled


def test_a_long_torso_drop_out_drops_the_band_or_the_episode(torso_session, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture) -> None:
    middle = torso_session.truth[1]["first"] + 20  # in the second reach
    folder = recorded_torso(tmp_path / "rec", with_gap(torso_session.samples, middle, 30))  # 0.5 s
    recording = read_recording(folder)
    dataset, report = build_dataset(recording, [torso_session.take])
    assert not dataset.has_torso and dataset.meta.schema_version == 1 and dataset.n_episodes == 6
    assert report.torso_dropped == "the torso band was absent longer than 0.1 s in 1 of 6 episodes (first: " \
                                   "prompt 1 (C3))"
    assert dataset.meta.source["torso"]["kept"] is False

    kept, report = build_dataset(recording, [torso_session.take], BuildConfig(torso_gaps="drop-episodes"))
    assert kept.has_torso and kept.n_episodes == 5 and report.torso_dropped is None
    assert report.rejected == [{"episode": "prompt 1 (C3)", "reason": "the torso band was absent longer than 0.1 s"}]
    assert list(kept.episodes().target_cell) == [c for c in CELLS if c != "C3"]

    take = motive_file(torso_session.take, tmp_path / "take.csv")
    assert main(["import", "mocap", str(folder), "--mocap", str(take), "--out", str(tmp_path / "ds")]) == 0
    assert "the dataset is built without the torso band: the torso band was absent longer than 0.1 s in 1 of 6 " \
           "episodes (first: prompt 1 (C3)); --torso-gaps drop-episodes keeps it" in capsys.readouterr().err
    assert not read_dataset(tmp_path / "ds").has_torso


def test_a_recording_takes_the_bands_of_the_first_sample(torso_session, capsys: pytest.CaptureFixture) -> None:
    from imureach.cli.record import _with_bands_of

    header = header_of(prompts_of(CELLS))
    three, two = torso_session.samples[0], dataclasses.replace(torso_session.samples[0], torso=None)
    assert _with_bands_of(header, three, resume=False).torso and not _with_bands_of(header, two, resume=False).torso
    assert _with_bands_of(header, three, resume=True) == header  # a resumed recording keeps its own bands
    assert "the band now has a torso IMU, but this recording was started without one" in capsys.readouterr().err
    with_torso = dataclasses.replace(header, torso=True)
    assert _with_bands_of(with_torso, two, resume=True) == with_torso
    assert "this recording's torso channels stay empty (NaN) from here on" in capsys.readouterr().err
