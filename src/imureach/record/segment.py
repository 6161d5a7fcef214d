"""Episodes at motion onset: the streaming predictor's onset detector, so training episodes start
where the live predictor's reaches will (``pre_onset_s`` before the detected onset)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.record.recording import EpisodeWindow, StreamPart
from imureach.stream.onset import OnsetConfig, OnsetDetector


@dataclass(frozen=True)
class Onset:
    onset_counter: int  # the sample where the motion started
    start_counter: int  # the episode's first sample


class EpisodeSegmenter:
    """Fed one sample at a time; ``update`` returns an ``Onset`` on the sample that confirms one."""

    def __init__(self, window: EpisodeWindow, sample_rate_hz: float, onset: OnsetConfig = OnsetConfig()) -> None:
        self.detector = OnsetDetector(onset, sample_rate_hz)
        self.pre_samples = round(window.pre_onset_s * sample_rate_hz)

    def reset(self) -> None:
        self.detector.reset()

    def update(self, counter: int, values: np.ndarray) -> Onset | None:
        ago = self.detector.update(values)
        if ago is None:
            return None
        return Onset(counter - ago, counter - ago - self.pre_samples)


def detect_onsets(segment: StreamPart, window: EpisodeWindow, sample_rate_hz: float,
                  onset: OnsetConfig = OnsetConfig()) -> list[Onset]:
    """Every onset in a stretch of samples, as the live recorder would have found it."""
    segmenter = EpisodeSegmenter(window, sample_rate_hz, onset)
    found = (segmenter.update(int(c), v) for c, v in zip(segment.counter, segment.values))
    return [o for o in found if o is not None]
