"""The streaming loop: source -> checks -> predictor -> sinks, counting every fault, never dying of one."""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from imureach.data.schema import IMU_CHANNELS
from imureach.stream.message import status_message, to_message
from imureach.stream.predictor import StreamError, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.stream.sinks import Sink
from imureach.stream.sources import Boundary, Idle, Waiting
from imureach.stream.validate import sample_problem

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PipelineConfig:
    counters_every_s: float = 1.0  # how often counters are published beside the predictions
    max_samples: int | None = None  # stop after this many samples (None: until the source ends)
    stale_after_s: float | None = None  # default: one sample period
    # with a spinning source, run the models once this long before the next sample is due, so
    # that sample finds their weights in cache (measured: -15 to -20 % model time at 60 Hz)
    warm_lead_s: float | None = 0.0025
    # while the source has nothing usable (absent, silent, or only unusable samples): a status
    # message to the sinks this often, a line for the user (``tell``) this often, and, if set,
    # give up (StreamError) after this long without a prediction
    status_every_s: float = 1.0
    tell_every_s: float = 30.0
    give_up_after_s: float | None = None


class Pipeline:
    def __init__(self, source, predictor: StreamingPredictor, sinks: list[Sink],
                 config: PipelineConfig = PipelineConfig(),
                 on_message: Callable[[dict, dict], None] | None = None,
                 tell: Callable[[str], None] | None = None) -> None:
        self.source, self.predictor, self.sinks, self.config = source, predictor, sinks, config
        self.on_message = on_message  # (message, truth of the current episode) for callers that watch
        self.tell = tell  # a line for the user while waiting (stderr for `imureach stream`)
        self.counters: Counter[str] = Counter()
        self._used = np.isin(np.array(IMU_CHANNELS), predictor.channels)
        self._stale_after_s = config.stale_after_s or 1.0 / predictor.sample_rate_hz
        self._checked_channels: tuple[str, ...] | None = None
        self._pending_lost = 0  # unusable samples since the last good one: lost, for the gap policy
        self._last_received_s = 0.0
        self._warmed = True  # the models ran since the last sample (nothing to warm before the first)
        self._last_prediction_s = self._last_status_s = self._last_told_s = 0.0  # set when run() starts
        self.truth: dict = {}

    def run(self) -> Counter[str]:
        """Until the source ends, ``max_samples`` or ``source.stop``; returns all counters."""
        self._check_channels()
        last_counters = self._last_prediction_s = time.perf_counter()
        self._last_status_s, self._last_told_s = last_counters, -math.inf
        silent = f"samples from {self.source.description}"
        for item in self.source:
            if isinstance(item, Waiting):
                self._waiting(item.what)
                continue
            if isinstance(item, Idle):
                self._maybe_warm()
                self._waiting(silent)
                continue
            if isinstance(item, Boundary):
                self._boundary(item)
                continue
            self._one(item)
            if self.config.max_samples is not None and self.counters["samples_in"] >= self.config.max_samples:
                break
            if time.perf_counter() - last_counters >= self.config.counters_every_s:
                self._publish_counters()
                last_counters = time.perf_counter()
        self._publish_counters()
        return self.all_counters()

    def _waiting(self, what: str) -> None:
        """No prediction now: past ``status_every_s`` without one, tell the sinks what the stream
        waits for; tell the user now and then; give up if asked to."""
        now = time.perf_counter()
        quiet = now - self._last_prediction_s
        limit = self.config.give_up_after_s
        if limit is not None and quiet >= limit:
            raise StreamError(f"no samples from {self.source.description} for {quiet:.0f} s (waiting for {what}); "
                              "check that the device is on and its port is right, or wait longer with --give-up-after")
        if quiet < self.config.status_every_s or now - self._last_status_s < self.config.status_every_s:
            return
        self._last_status_s = now
        self.counters["status_sent"] += 1
        status = status_message(self.source.description, what, quiet)
        for sink in self.sinks:
            try:
                getattr(sink, "publish_status", lambda _: None)(status)  # a sink of its own may lack it
            except Exception:
                self.counters["sink_errors"] += 1
        if self.tell is not None and now - self._last_told_s >= self.config.tell_every_s:
            self._last_told_s = now
            until = "until stopped (--give-up-after SECONDS stops sooner)" if limit is None \
                else f"giving up after {limit:g} s"
            self.tell(f"no samples for {quiet:.0f} s: waiting for {what}, {until}")

    def _maybe_warm(self) -> None:
        lead = self.config.warm_lead_s
        if lead is None or self._warmed:
            return
        if time.perf_counter() - self._last_received_s >= 1.0 / self.predictor.sample_rate_hz - lead:
            self.predictor.warm()
            self._warmed = True

    def _check_channels(self) -> None:
        channels = tuple(self.source.channels)
        if channels != self._checked_channels:  # at start, and if a framed device changes its mask
            self.predictor.check_stream(channels, self.source.sample_rate_hz, self.source.description)
            self._checked_channels = channels

    def _boundary(self, boundary: Boundary) -> None:
        self.counters[f"boundary_{boundary.reason}"] += 1
        donning = boundary.truth.get("donning")
        if donning is not None and donning != self.truth.get("donning", donning):
            self.counters["new_donnings"] += 1
            self.predictor.new_donning()  # another session's bands: their mount is learnt afresh
        self.truth = boundary.truth
        self._pending_lost = 0
        self.predictor.reset()

    def _one(self, sample: ImuSample) -> None:
        self.counters["samples_in"] += 1
        problem = sample_problem(sample.values, self._used)
        if problem is not None:
            self.counters[problem] += 1
            self._pending_lost += 1 + sample.lost_before  # an unusable sample is a lost one
            self._waiting(f"usable samples from {self.source.description} (they arrive {problem})")
            return
        if self._pending_lost:
            sample = dataclasses.replace(sample, lost_before=sample.lost_before + self._pending_lost)
            self._pending_lost = 0
        if sample.lost_before:
            self.counters["gaps"] += 1
        self._check_channels()
        try:
            prediction = self.predictor.step(sample)
        except StreamError:
            raise
        except Exception:  # a model or runtime failure must not stop the loop: count, log once, go on
            self._predictor_failed("on a sample")
            self._waiting("a prediction (the model fails on the samples)")
            return
        self._last_received_s, self._warmed = sample.received_s, False
        self._last_prediction_s = time.perf_counter()
        message = to_message(prediction, self.predictor.sample_rate_hz, self._stale_after_s,
                             self.predictor.board)
        self.counters["predictions"] += 1
        if "stale" in message["flags"]:
            self.counters["stale"] += 1
        for sink in self.sinks:
            try:
                with_sample = getattr(sink, "publish_sample", None)  # a sink that logs the raw sample too
                if with_sample is not None:
                    with_sample(sample, message)
                else:
                    sink.publish(message)
            except Exception:
                self.counters["sink_errors"] += 1
        if self.on_message is not None:
            self.on_message(message, self.truth)
        self._settle()

    def _settle(self) -> None:
        """What the predictor can do once the prediction is out (a refit of the bands' mount): off the
        sample's latency. A failure there is the predictor's, counted as one, and never stops the loop."""
        try:
            self.predictor.settle()
        except Exception:
            self._predictor_failed("after a sample")

    def _predictor_failed(self, when: str) -> None:
        """Count a predictor failure (inside an except block); the first one is logged with its traceback."""
        self.counters["predictor_errors"] += 1
        if self.counters["predictor_errors"] == 1:
            log.exception("predictor failed %s; counting further failures silently", when)

    def all_counters(self) -> Counter[str]:
        merged = Counter(self.counters)
        merged.update(getattr(self.predictor, "counters", {}))
        merged.update(getattr(self.source, "counters", {}))
        decoder = getattr(self.source, "decoder", None)
        if decoder is not None:
            merged.update({f"decoder_{k}": v for k, v in decoder.counters.items()})
        for sink in self.sinks:
            merged.update(sink.counters)
        return merged

    def _publish_counters(self) -> None:
        counters = dict(self.all_counters())
        for sink in self.sinks:
            try:
                sink.publish_counters(counters)
            except Exception:
                self.counters["sink_errors"] += 1

