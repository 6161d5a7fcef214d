"""The guided session against a simulated device: episodes on disk as they finish, nothing lost on
an interruption, resumable, and a dataset whose labels match the simulator's truth."""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest

from imureach.data.schema import MARKER_COLUMNS
from imureach.record.build import BuildConfig, build_dataset
from imureach.record.recording import RecordingWriter, read_recording
from imureach.record.segment import detect_onsets
from imureach.record.session import GuidedSession, SessionConfig
from imureach.stream.sources import Boundary
from tests.record.sessions import CELLS, QUICK, RATE, UNIX_MINUS_PERF, header_of, prompts_of, record


def test_every_prompt_is_one_episode_around_its_reach(recorded: Path, session) -> None:
    recording = read_recording(recorded)
    episodes = recording.episodes()
    assert [e["cell"] for e in episodes] == CELLS
    assert [e["block"] for e in episodes] == [0, 0, 0, 1, 1, 1]
    assert [e["event"] for e in recording.events if e["event"] in ("donning", "complete")] == ["donning", "complete"]
    for episode, truth in zip(episodes, session.truth):
        # the gyroscope's onset follows the wrist's first motion by up to half a second (the wrist
        # turns slowly at first); the recorder's window starts 0.3 s before it, as the live predictor's do
        moved = np.flatnonzero(np.linalg.norm(np.diff(session.markers_m[:, 6:9], axis=0), axis=1) * RATE > 0.05)
        true_onset = moved[moved >= truth["first"]][0]
        assert 0 <= episode["onset_counter"] - true_onset <= 30
        assert episode["onset_counter"] - episode["start_counter"] == 18
    # a part per finished episode, written before its event: every sample up to the last one is on disk
    assert len(recording.parts) == 6
    assert sum(len(p.counter) for p in recording.parts) == episodes[-1]["start_counter"] + 120


def test_cutting_the_stored_stream_finds_the_live_episodes(recorded: Path) -> None:
    recording = read_recording(recorded)
    offline = detect_onsets(recording.segments()[0], recording.header.window, RATE)
    live = [(e["onset_counter"], e["start_counter"]) for e in recording.episodes()]
    assert [(o.onset_counter, o.start_counter) for o in offline] == live


def test_the_dataset_labels_are_the_simulators_truth(recorded: Path, session) -> None:
    dataset, report = build_dataset(read_recording(recorded), [session.take])
    assert report.rejected == [] and report.prompted_elsewhere == 0
    assert list(dataset.episodes().target_cell) == CELLS
    assert list(dataset.episodes().session) == [0, 0, 0, 1, 1, 1]
    targets = dataset.frames(("target_x", "target_y", "target_z"))[:, 0]
    truth = np.array([t["final_wrist_m"] for t in session.truth])
    assert np.abs(targets - truth).max() < 3e-3  # the episode may end before the reach did: postural sway
    # each episode starts 0.3 s before the wrist moves, and every frame's markers are the simulator's
    # at that sample: the clocks line up to a few ms
    starts = [w["start_counter"] for w in dataset.meta.source["windows"]]
    speed = np.linalg.norm(np.diff(session.markers_m[:, 6:9], axis=0), axis=1) * RATE
    for start in starts:
        moving = np.convolve(speed[start:start + 60] > 0.05, np.ones(5), "valid") == 5  # 5 samples in a row
        assert abs(int(np.argmax(moving)) - 18) <= 4  # within 70 ms: the speed is noisy near the threshold
    expected = np.stack([session.markers_m[s:s + 120] for s in starts])
    error = np.linalg.norm((dataset.frames(MARKER_COLUMNS) - expected).reshape(6, 120, 3, 3), axis=-1)
    assert error.max() < 0.006 and np.median(error) < 0.001


@pytest.mark.hostile("kill mid-recording", data=True)
def test_interrupting_keeps_every_finished_episode_and_resume_continues(session, tmp_path: Path) -> None:
    folder = tmp_path / "rec"
    stop_at = session.truth[3]["first"] + 30  # in the middle of the fourth reach

    def interrupted():
        yield from session.samples[:stop_at]
        raise KeyboardInterrupt

    summary = record(folder, interrupted())
    assert (summary.recorded, summary.remaining, summary.interrupted) == (3, 3, True)
    recording = read_recording(folder)
    assert [e["cell"] for e in recording.episodes()] == CELLS[:3]
    assert recording.events[-1]["event"] == "interrupted" and recording.events[-1]["next_prompt"] == 3
    assert sum(len(p.counter) for p in recording.parts) == stop_at  # the unfinished stretch was kept too
    # the participant repeats the fourth reach; the resumed run is a new segment of the same recording
    again = session.samples[session.truth[3]["first"] - 60:]
    summary = record(folder, iter(again), resume=True)
    assert (summary.recorded, summary.remaining) == (3, 0)
    recording = read_recording(folder)
    assert [e["cell"] for e in recording.episodes()] == CELLS
    assert [e["segment"] for e in recording.episodes()] == [0, 0, 0, 1, 1, 1]


@pytest.mark.hostile("serial fault", data=True)
def test_a_link_lost_mid_reach_repeats_the_prompt(session, tmp_path: Path) -> None:
    cut = session.truth[1]["first"] + 40

    def flaky():
        yield from session.samples[:cut]
        yield Boundary("reconnect")
        yield from session.samples[cut:]

    summary = record(tmp_path / "rec", flaky())
    assert (summary.reconnects, summary.repeated) == (1, 1)
    episodes = read_recording(tmp_path / "rec").episodes()
    # the second prompt was taken again by the next reach, in the new segment
    assert [(e["prompt"], e["segment"]) for e in episodes] == [(0, 0), (1, 1), (2, 1), (3, 1), (4, 1)]


@pytest.mark.hostile("kill mid-recording", data=True)
def test_long_pauses_are_on_disk_every_ten_seconds(session, tmp_path: Path) -> None:
    from imureach.record.plan import Prompt

    # every reach comes before "go": 22 s of samples and no episode
    def interrupted():
        yield from session.samples
        raise KeyboardInterrupt

    header = header_of(prompts_of(CELLS))
    writer = RecordingWriter(tmp_path / "rec", header)
    config = SessionConfig(countdown_s=60.0, prompt_timeout_s=120.0, wait_for_enter=False)
    GuidedSession(writer, [Prompt(0, 0, "A0")], config, out=io.StringIO(),
                  unix_minus_perf_s=UNIX_MINUS_PERF).run(interrupted())
    parts = read_recording(tmp_path / "rec").parts
    assert len(session.samples) == 1320
    assert [len(p.counter) for p in parts] == [600, 600, 120]  # the last one written at Ctrl-C


def test_a_reach_before_go_is_not_taken(session, tmp_path: Path) -> None:
    # reaches start every 3.5 s, 1.5-2.5 s after the prompt that follows an episode: with a 3 s
    # countdown each is early, and the next one (3.5 s later) is taken for the standing prompt
    summary = record(tmp_path / "rec", iter(session.samples), config=SessionConfig(countdown_s=3.0,
                                                                                   wait_for_enter=False))
    assert (summary.too_early, summary.recorded) == (3, 3)


@pytest.mark.hostile("kill mid-recording", data=True)
def test_a_crash_mid_write_leaves_a_readable_recording(recorded: Path, tmp_path: Path) -> None:
    import shutil

    folder = tmp_path / "rec"
    shutil.copytree(recorded, folder)
    (folder / "stream" / ".part-000006.parquet.tmp").write_bytes(b"PAR1 half a file")
    with open(folder / "events.jsonl", "a") as events:
        events.write('{"event": "episode", "prom')  # the power went mid-line
    recording = read_recording(folder)
    assert len(recording.episodes()) == 6 and len(recording.parts) == 6
    lines = (folder / "events.jsonl").read_text().splitlines()
    lines.insert(2, "not json")
    (folder / "events.jsonl").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match=r"events.jsonl:3: not a JSON event line; the file was edited or damaged"):
        read_recording(folder)


@pytest.mark.hostile("kill mid-recording", data=True)
def test_resuming_after_a_crash_mid_line_keeps_the_recording_readable(recorded: Path, session,
                                                                         tmp_path: Path) -> None:
    import shutil

    folder = tmp_path / "rec"
    shutil.copytree(recorded, folder)
    with open(folder / "events.jsonl", "a") as events:
        events.write('{"event": "episode", "prom')  # the power went mid-line
    record(folder, iter(session.samples[:200]), resume=True)
    recording = read_recording(folder)  # the cut line is gone, the resumed run's events follow
    assert len(recording.episodes()) == 6
    assert [e["event"] for e in recording.events[-2:]] == ["complete", "complete"]


@pytest.mark.hostile("damaged recording")
def test_plans_with_cells_off_the_board_are_refused(tmp_path: Path) -> None:
    from imureach.record.plan import Prompt, read_plan, write_plan
    from imureach.sim.reaches import band_reaches

    write_plan([Prompt(0, 0, "A0"), Prompt(1, 0, "Z9")], tmp_path / "plan.json")
    with pytest.raises(ValueError, match=r"plan.json: prompt 1: cell 'Z9' is outside the 7x6 board"):
        read_plan(tmp_path / "plan.json")
    with pytest.raises(ValueError, match=r"cell 'Z9' is outside the 7x6 board"):
        next(band_reaches(1000, 0, ("Z9",)))


@pytest.mark.hostile("damaged recording")
def test_reading_something_else_says_what_it_is(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"is not a recording \(make one with `imureach record --out DIR`\)"):
        read_recording(tmp_path)
    (tmp_path / "recording.json").write_text(json.dumps({"format": "imureach.dataset"}))
    with pytest.raises(ValueError, match=r'not an imureach recording \(expected "format": "imureach.recording"\)'):
        read_recording(tmp_path)


def test_episodes_that_cannot_be_labelled_are_left_out_with_the_reason(recorded: Path, session) -> None:
    take = session.take
    wrist = take.markers["wrist"].copy()
    start, = np.flatnonzero(take.time_s >= take.time_s[len(take.time_s) // 2])[:1]
    hidden = (take.time_s >= take.time_s[start]) & (take.time_s < take.time_s[start] + 6.0)  # a long occlusion
    wrist[hidden] = np.nan
    from dataclasses import replace

    dataset, report = build_dataset(read_recording(recorded), [replace(take, markers={**take.markers, "wrist": wrist})])
    assert report.rejected and all(r["reason"] == "the wrist marker was hidden longer than 0.25 s"
                                   for r in report.rejected)
    assert dataset.n_episodes == 6 - len(report.rejected)
    assert dataset.meta.source["rejected"] == report.rejected


def test_a_known_clock_offset_skips_the_search(recorded: Path, session) -> None:
    offset = float(session.true_unix(0.0))  # a shared sync pulse gives the offset (the 40 ppm drift aside)
    dataset, report = build_dataset(read_recording(recorded), [session.take], BuildConfig(clock_offset_s=offset))
    assert list(dataset.episodes().target_cell) == CELLS
    assert report.clocks[0]["episodes_used"] == 0 and report.clocks[0]["unix_at_ref_s"] == offset
    starts = [w["start_counter"] for w in dataset.meta.source["windows"]]
    expected = np.stack([session.markers_m[s:s + 120] for s in starts])
    assert np.abs(dataset.frames(MARKER_COLUMNS) - expected).max() < 0.01
    # and a wrong offset labels the wrong moments: the offset is used, not searched
    shifted, _ = build_dataset(read_recording(recorded), [session.take], BuildConfig(clock_offset_s=offset + 0.5))
    starts = [w["start_counter"] for w in shifted.meta.source["windows"]]
    truth = np.stack([session.markers_m[s:s + 120] for s in starts])
    assert np.abs(shifted.frames(MARKER_COLUMNS) - truth).max() > 0.05


def test_the_operator_sees_levels_rate_and_link(session, tmp_path: Path) -> None:
    out = io.StringIO()
    header = header_of(prompts_of(CELLS[:2]))
    writer = RecordingWriter(tmp_path / "rec", header)
    config = dataclasses.replace(QUICK, log_levels_every_s=2.0)
    GuidedSession(writer, list(header.plan), config, out=out, unix_minus_perf_s=UNIX_MINUS_PERF).run(
        iter(session.samples))
    levels = [line for line in out.getvalue().splitlines() if line.startswith("  levels: ")]
    assert levels and "| 60.0 Hz | lost 0 | link ok" in levels[-1] and "wrist |w|" in levels[-1]
    assert "[1/2] reach to A0 (block 1), go in 0.3 s" in out.getvalue()

    from imureach.record.session import Levels

    monitor = Levels()
    absent = session.samples[0].values.copy()
    absent[9:] = np.nan  # the upper-arm band stopped answering
    monitor.update(dataclasses.replace(session.samples[0], values=absent, lost_before=2))
    assert "upper arm ABSENT (check its cable and address)" in monitor.line() and "lost 2" in monitor.line()


def test_cutting_at_every_onset_keeps_the_blocks(recorded: Path, session) -> None:
    dataset, report = build_dataset(read_recording(recorded), [session.take], BuildConfig(episodes="onsets"))
    assert list(dataset.episodes().target_cell) == CELLS and list(dataset.episodes().session) == [0, 0, 0, 1, 1, 1]
