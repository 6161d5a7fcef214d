"""The guided recording session: prompt a cell, count down, catch the reach at its onset, keep it.

Every sample the device sends goes to the recording as it arrives; an episode is the window the
streaming predictor would see (``pre_onset_s`` before the detected onset, ``length`` frames), and
it is flushed to disk the moment its last sample arrives. A lost link or an early start repeats
the prompt; a block's end asks for the bands to be taken off and put on again.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable, TextIO

import numpy as np

from imureach.errors import InputError
from imureach.record.plan import Prompt
from imureach.record.recording import RecordingWriter
from imureach.record.segment import EpisodeSegmenter, Onset
from imureach.stream.sample import ImuSample
from imureach.stream.sources import Boundary


@dataclass(frozen=True)
class SessionConfig:
    countdown_s: float = 1.0  # after the prompt, "go" this much later; reaches before it are too early
    prompt_timeout_s: float = 15.0  # no reach this long: prompt again
    wait_for_enter: bool = True  # at a block's end, wait for Enter once the bands are on again
    levels_every_s: float = 0.5  # on a terminal, the levels line is redrawn this often
    log_levels_every_s: float = 10.0  # elsewhere (a log file), printed this often
    flush_every_s: float = 10.0  # between episodes (a donning pause, a slow participant), samples go to disk this often

    def __post_init__(self) -> None:
        if self.countdown_s < 0 or self.prompt_timeout_s <= self.countdown_s:
            raise InputError("session: countdown_s must be >= 0 and prompt_timeout_s longer than it")


@dataclass
class SessionSummary:
    recorded: int = 0
    remaining: int = 0
    too_early: int = 0
    repeated: int = 0  # prompts shown again: no reach in time, or the link dropped mid-reach
    lost_samples: int = 0
    reconnects: int = 0
    interrupted: bool = False


class Levels:
    """What the operator watches: each band's signal magnitudes (the torso's too, where the device
    has it), the sample rate and the link."""

    def __init__(self) -> None:
        self.arrivals: deque[float] = deque(maxlen=120)
        self.values: np.ndarray | None = None
        self.torso: np.ndarray | None = None
        self.lost = 0
        self.link = "waiting for data"

    def update(self, sample: ImuSample) -> None:
        self.arrivals.append(sample.received_s)
        self.values, self.torso = sample.values, sample.torso
        self.lost += sample.lost_before
        self.link = "ok"

    def line(self) -> str:
        if self.values is None:
            return f"link: {self.link}"
        rate = (len(self.arrivals) - 1) / (self.arrivals[-1] - self.arrivals[0]) if len(self.arrivals) > 1 else 0.0
        bands = [_band_levels(name, self.values[o:o + 9].astype(np.float64))
                 for name, o in (("wrist", 0), ("upper arm", 9))]
        if self.torso is not None:
            bands.append(_band_levels("torso", self.torso.astype(np.float64)))
        return f"{' | '.join(bands)} | {rate:4.1f} Hz | lost {self.lost} | link {self.link}"


def _band_levels(name: str, v: np.ndarray) -> str:
    if np.isnan(v).any():
        return f"{name} ABSENT (check its cable and address)"
    return (f"{name} |w| {np.linalg.norm(v[0:3]):5.2f} rad/s |a| {np.linalg.norm(v[3:6]):5.2f} m/s^2 "
            f"|B| {np.linalg.norm(v[6:9]):5.1f} uT")


class GuidedSession:
    """Runs the plan's remaining prompts against a source of samples, writing through ``writer``."""

    def __init__(self, writer: RecordingWriter, prompts: list[Prompt], config: SessionConfig,
                 out: TextIO = sys.stdout, ask: Callable[[str, threading.Event], None] | None = None,
                 unix_minus_perf_s: float | None = None) -> None:
        self.writer = writer
        self.header = writer.header
        self.todo = deque(prompts)
        self.config = config
        self.out = out
        self.ask = ask or _ask_in_background
        self.summary = SessionSummary(remaining=len(prompts))
        self.levels = Levels()
        self.segmenter = EpisodeSegmenter(self.header.window, self.header.sample_rate_hz)
        # samples carry perf_counter arrival times; the recording keeps Unix times, as mocap files do
        self._unix_minus_perf = time.time() - time.perf_counter() if unix_minus_perf_s is None else unix_minus_perf_s
        self._now: float | None = None  # the newest sample's arrival (perf_counter s): the session's clock
        self._prompted_at: float | None = None  # None: no prompt standing
        self._prompt_due = False  # a prompt was shown before any sample arrived: its clock starts then
        self._episode: Onset | None = None
        self._resume_event: threading.Event | None = None
        self._last_levels = 0.0

    def run(self, source) -> SessionSummary:
        """Until every prompt is done, the source ends, or Ctrl-C (which keeps what was recorded)."""
        self._prompt()
        try:
            for item in source:
                if isinstance(item, Boundary):
                    self._reconnected()
                elif isinstance(item, ImuSample):
                    self._sample(item)
                if not self.todo:
                    break
        except KeyboardInterrupt:
            self.summary.interrupted = True
        finally:
            self._close()
        return self.summary

    # --- per sample -----------------------------------------------------------------------------

    def _sample(self, sample: ImuSample) -> None:
        self.levels.update(sample)
        self.summary.lost_samples += sample.lost_before
        counter = self.writer.append(sample.values, sample.received_s + self._unix_minus_perf, sample.lost_before,
                                     sample.torso)
        onset = self.segmenter.update(counter, sample.values)
        now = self._now = sample.received_s
        if self._prompt_due:
            self._prompted_at, self._prompt_due = now, False
        self._show_levels(now)
        if self._episode is None and self.writer.buffered >= self.config.flush_every_s * self.header.sample_rate_hz:
            self.writer.flush()  # the rests matter to the alignment: keep them too
        if self._resume_event is not None:  # re-donning between blocks
            if self._resume_event.is_set():
                self._resume_event = None
                self.segmenter.reset()
                self._prompt()
            return
        if self._episode is not None:
            if counter >= self._episode.start_counter + self.header.window.length - 1:
                self._episode_done()
            return
        if self._prompted_at is None:
            return
        if onset is not None:
            self._onset(onset, now - (counter - onset.onset_counter) / self.header.sample_rate_hz)
        elif now - self._prompted_at > self.config.prompt_timeout_s:
            self.summary.repeated += 1
            self._prompt(again=True)

    def _onset(self, onset: Onset, started_s: float) -> None:
        """``started_s``: when the motion started (the detector confirms it a few samples later)."""
        if onset.start_counter < 0:
            return  # the link came back mid-motion: its start was not recorded
        if started_s - self._prompted_at < self.config.countdown_s:
            self.summary.too_early += 1
            self._say("  too early: wait for 'go', then reach")
            return
        self._episode = onset

    def _episode_done(self) -> None:
        prompt = self.todo.popleft()
        onset, self._episode = self._episode, None
        self.writer.flush()  # the samples are on disk before the episode is on record
        self.writer.log("episode", prompt=prompt.number, block=prompt.block, cell=prompt.cell,
                        segment=self.writer.segment, start_counter=onset.start_counter,
                        onset_counter=onset.onset_counter)
        self.summary.recorded += 1
        self.summary.remaining = len(self.todo)
        self._say(f"  recorded {prompt.cell} ({self.summary.recorded} done, {len(self.todo)} to go)")
        if self.todo and self.todo[0].block != prompt.block:
            self._donning(self.todo[0].block)
        else:
            self._prompt()

    def _reconnected(self) -> None:
        self.summary.reconnects += 1
        self.levels.link = "reconnected"
        self.writer.log("reconnect", segment=self.writer.segment + 1)
        self.writer.new_segment()
        self.segmenter.reset()
        if self._episode is not None:
            self._episode = None
            self.summary.repeated += 1
            self._say("  the link dropped during the reach: once more")
            self._prompt(again=True)

    # --- prompts ----------------------------------------------------------------------------------

    def _prompt(self, again: bool = False) -> None:
        if not self.todo:
            return
        prompt = self.todo[0]
        self._prompted_at, self._prompt_due = self._now, self._now is None
        word = "again: " if again else ""
        self._say(f"[{prompt.number + 1}/{len(self.header.plan)}] {word}reach to {prompt.cell} "
                  f"(block {prompt.block + 1}), go in {self.config.countdown_s:g} s")

    def _donning(self, block: int) -> None:
        self.writer.log("donning", block=block, segment=self.writer.segment, counter=self.writer.counter)
        self._prompted_at = None
        self._resume_event = threading.Event()
        message = f"block {block} done: take both bands off, put them on again, then press Enter"
        if self.config.wait_for_enter:
            self.ask(message, self._resume_event)
        else:
            self._say(message.split(",")[0] + " (not waiting)")
            self._resume_event.set()

    # --- output -----------------------------------------------------------------------------------

    def _show_levels(self, now: float) -> None:
        terminal = self.out.isatty()
        if now - self._last_levels < (self.config.levels_every_s if terminal else self.config.log_levels_every_s):
            return
        self._last_levels = now
        if terminal:
            self.out.write("\r" + self.levels.line()[:220] + "\x1b[K")
            self.out.flush()
        else:
            print("  levels: " + self.levels.line(), file=self.out, flush=True)

    def _say(self, text: str) -> None:
        prefix = "\r\x1b[K" if self.out.isatty() else ""
        print(prefix + text, file=self.out, flush=True)

    def _close(self) -> None:
        if self.todo:
            self.writer.log("interrupted" if self.summary.interrupted else "stopped", next_prompt=self.todo[0].number)
        else:
            self.writer.log("complete")
        self.writer.close()
        self.summary.remaining = len(self.todo)


def _ask_in_background(message: str, done: threading.Event) -> None:
    """Wait for Enter on another thread, so the samples keep being read meanwhile."""
    print(message, flush=True)

    def wait() -> None:
        try:
            sys.stdin.readline()
        finally:
            done.set()

    threading.Thread(target=wait, daemon=True).start()
