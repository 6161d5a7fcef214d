"""The streaming predictor: one IMU sample in, the current wrist estimate and (once a window of
H samples of the current reach exists) the reach's target out.

It runs the same models on the same inputs as batch evaluation (the kind's batch ``predict`` in
``imureach.models.registry``), one sample at a time, the target model through its kind's stepper
(``imureach.models.stepper``): a reach's prediction at its frame t equals the batch prediction at t.
The exceptions: a wrist model in the mount's frames (the stream reads the bands by the mount learnt
so far, batch by each donning's fit over all its samples; docs/streaming.md); a given shoulder's
lean from the board once the hand has stopped, and an own shoulder held through the reach
(``PredictorConfig.trunk_lean``, ``hold_shoulder``), which only a stream applies.
Loads a checkpoint; imports no training code.
"""

from __future__ import annotations

import logging
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from imureach.data.board import Board
from imureach.data.schema import IMU_CHANNELS
from imureach.errors import ImureachError, InputError
from imureach.features.device import quiet_sample
from imureach.features.mount import Mount, MountTracker
from imureach.models.armvec.board_lean import BoardLean, BoardLeanConfig, RestShoulder, board_point, lean_along_arm
from imureach.models.armvec.torso import reads_torso, with_torso
from imureach.models.body import check_body, reference_body
from imureach.models.checkpoint import Checkpoint
from imureach.models.inference import mount_device
from imureach.models.registry import WRIST, model_kind
from imureach.models.stepper import Stepper
from imureach.models.target import assemble_inputs
from imureach.stream.onset import OnsetConfig, OnsetDetector, StopConfig, StopDetector
from imureach.stream.runtime import make_runtime
from imureach.stream.sample import ImuSample
from imureach.stream.threads import check_threads

ONSET_MODES = ("detect", "none")
# onset "detect": the trunk lean's start reading follows the sternum band while the arm is still
# with this weight per sample (about 0.25 s at 60 Hz): the rest before a reach, not one sample's noise
LEAN_START_WEIGHT = 1.0 / 15.0
HOLD_SHOULDER_S = 0.15  # PredictorConfig.hold_shoulder: the rest the own shoulder is held from (9 samples at 60 Hz)
MOUNT_REFUSALS_TOLD = 10  # refused refits (30 poses each: 5 s at rest) before the stream says so
log = logging.getLogger(__name__)


class StreamError(ImureachError, ValueError):
    """A stream that this model cannot be used on; the message names the mismatch and the fix."""


@dataclass(frozen=True)
class PredictorConfig:
    runtime: str = "torch"  # "torch" | "onnx" (files from `imureach export`)
    # "detect": a reach starts at motion onset found in the wrist gyroscope; "none": at the
    # first sample after reset() (replayed episodes, or an external trigger calling reset())
    onset: str = "detect"
    onset_detector: OnsetConfig = field(default_factory=OnsetConfig)
    stop_detector: StopConfig = field(default_factory=StopConfig)  # when a reach's motion is over (flag "stopped")
    pre_onset_s: float = 0.3  # the training episodes start 0.1-0.5 s before the motion does
    max_fill_samples: int = 3  # gaps up to this are bridged by interpolation; longer ones end the reach
    # the models learnt from 2 s episodes: later in a reach the target is held at its last value
    # (flag "held") rather than predicted from windows unlike any seen in training; None: never hold
    hold_after_s: float | None = 2.0
    # ONNX Runtime's threads per model (None: one per core); PyTorch's are the process's, see
    # imureach.stream.threads. One: a sample at a time gains nothing from more (docs/streaming.md)
    onnx_threads: int | None = 1
    # the shoulder's place, (x, y, z) m, board frame, for a wrist model that keeps it separate
    # (kind "armvec"): the one run-time input that replaces the model's own estimate
    # (calibration, a torso band); None: the model's estimate. Refused for a model without one
    shoulder_m: tuple[float, float, float] | None = None
    # a given shoulder (shoulder_m, a profile, hand-overs) is its place at the reach's start: add the
    # trunk's lean since then, where the wrist model estimates it from the torso band
    # (ArmVecModelConfig.trunk_lean), else the board's once the hand has stopped
    # (imureach.models.armvec.board_lean); False: the given place all through the reach
    trunk_lean: bool = True
    board_lean: BoardLeanConfig = field(default_factory=BoardLeanConfig)  # the board's lean's gates (trunk_lean)
    # the model's own shoulder (none given) held through each reach at its mean over the reach's
    # first HOLD_SHOULDER_S (onset "none": the episode begins at rest) or, onset "detect", its running
    # mean while the arm is still away from the board, and then moved with the trunk's lean as a
    # given one is: where the person stands does not change within a reach, and a model that has
    # seen one body reads a body never seen worse while the arm moves (docs/models.md). False: the
    # estimate of each sample
    hold_shoulder: bool = False
    # the participant's (height, upper arm, forearm), m, for a wrist model with body inputs
    # (imureach.models.body); None: the model's reference body (its training mean). Refused for
    # a model without body inputs
    body_m: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.onset not in ONSET_MODES:
            raise InputError(f"onset must be one of {ONSET_MODES}, got {self.onset!r}")
        if self.pre_onset_s < 0 or self.max_fill_samples < 0:
            raise InputError("pre_onset_s and max_fill_samples must not be negative")
        if self.hold_after_s is not None and self.hold_after_s <= 0:
            raise InputError("hold_after_s must be positive (or None)")
        if self.onnx_threads is not None:
            check_threads(self.onnx_threads, "onnx_threads")
        shoulder = self.shoulder_m
        if shoulder is not None and not (len(shoulder) == 3 and np.isfinite(shoulder).all()):
            raise InputError(f"shoulder_m must be three finite coordinates in m (x, y, z, board frame), "
                             f"got {self.shoulder_m!r}")
        if self.body_m is not None:
            check_body(self.body_m, "body_m")


@dataclass(frozen=True, slots=True)
class Prediction:
    """What one sample yields. Positions are (3,) float32, m, board frame."""

    received_s: float  # host clock when the sample's last byte arrived (perf_counter)
    seq: int | None
    device_time_s: float | None
    wrist_m: np.ndarray | None  # None for a plain-LSTM checkpoint without a wrist model
    target_m: np.ndarray | None  # None until the current reach has H samples
    reach: int  # reaches started since the last reset; -1 before the first
    reach_samples: int  # samples of the current reach so far, this one included (0 outside one)
    compute_s: float  # model time for this sample
    # "onset", "moving", "stopped" (the reach's motion is over: both bands at rest since it ended,
    # imureach.stream.onset.StopDetector), "gap", "filled", "held", "nonfinite", "no_torso" (a wrist
    # model that reads the torso band had none for this sample: its two-band path)
    flags: frozenset[str] = frozenset()
    # with a target, from a model that gives one (kind "posterior"): where the reach may end
    distribution: "CellDistribution | None" = None
    stops: int = 0  # the reach's stops so far (StopDetector): a later one ends a pause on the way


@dataclass(frozen=True, slots=True)
class CellDistribution:
    """A target's distribution over the board's cells (``cells`` names them, the board's order):
    (C,) probabilities, and (C, 3) means and per-axis standard deviations, m, board frame, of the
    final wrist if the reach goes to each cell. ``target_m`` is its point of least expected distance."""

    cells: tuple[str, ...]
    probs: np.ndarray
    means_m: np.ndarray
    sds_m: np.ndarray

    def shifted(self, offset_m: np.ndarray) -> "CellDistribution":
        return CellDistribution(self.cells, self.probs, self.means_m + offset_m, self.sds_m)


class StreamingPredictor:
    def __init__(self, checkpoint: Checkpoint, config: PredictorConfig = PredictorConfig()) -> None:
        self.config = config
        self.sample_rate_hz = checkpoint.sample_rate_hz
        self.board = checkpoint.board or Board()  # names the target's cell (older checkpoints: default)
        self.target_model, self.wrist_model = _split(checkpoint)
        top, threads = checkpoint.path, config.onnx_threads
        self._wrist = make_runtime(config.runtime, self.wrist_model, top, threads) if self.wrist_model else None
        # nonfinite_predictions: samples whose wrist estimate or target held NaN or infinity (never published)
        self.counters: Counter[str] = Counter()
        self._target_config = self.target_model.model.config if self.target_model else None
        self._wrist_index = _indices(self.wrist_model.channels) if self.wrist_model else None
        # (3,) m, NaN for the model's own estimate; None: the wrist model takes no shoulder
        self.shoulder_m = _shoulder(self.wrist_model, config.shoulder_m)
        self.body_m = _body(self.wrist_model, config.body_m)  # (3,) m, or None: the model takes no body
        # whether the wrist model reads the torso band (a target model on it was trained on its
        # estimates with the torso: imureach.models.registry.predict)
        self._reads_torso = bool(self.wrist_model) and reads_torso(self.wrist_model.model)
        # a wrist model that reads the bands in the nominal mount's frames learns this donning's mount
        # from the stream's poses at rest (imureach.features.mount); None: it reads them as they come
        device = mount_device(self.wrist_model.model) if self.wrist_model else None
        self._mount = None if device is None else MountTracker(device)
        self._torso: np.ndarray | None = None  # (9,) the current sample's torso reading; None: absent
        lean = getattr(self.wrist_model.model, "lean", None) if self.wrist_model else None
        self._lean = lean() if lean is not None and config.trunk_lean else None  # LeanFit, or None
        # where no torso band's lean is at hand: the board's, at the reach's end (None: none)
        given = config.trunk_lean and self.shoulder_m is not None
        self._board_lean = BoardLean(self.board, config.board_lean) if given else None
        self._model_arm_m = _model_arm_m(self.wrist_model, self.body_m)  # the board's lean checks the arm's extension
        if config.hold_shoulder and self.shoulder_m is None:
            raise StreamError("holding the shoulder needs a wrist model that keeps the shoulder separate (kind "
                              "armvec); drop --hold-shoulder")
        rest = round(HOLD_SHOULDER_S * self.sample_rate_hz)
        self._rest_shoulder = RestShoulder(rest) if config.hold_shoulder else None  # the own shoulder, held
        self._torso_was_there = True  # whether the previous sample had it: a gap counts once, at its start
        self._told_two_band = False
        self.offset_m: np.ndarray | None = None  # (3,) m added to the outputs (set_offset); None: none
        self.arm_scale = 1.0  # the arm vector's scale (set_arm_scale), an armvec model only
        self._raw_index = (_indices(self.target_model.channels)
                           if self._target_config and self._target_config.uses_raw else None)
        self._pre_samples = round(config.pre_onset_s * self.sample_rate_hz)
        self._hold_after = None if config.hold_after_s is None else round(config.hold_after_s * self.sample_rate_hz)
        # how far back a reach may start: onset detection confirms it after the motion began
        lookback = self._pre_samples + config.onset_detector.confirm_samples
        self._stepper = _stepper(self.target_model, config, lookback) if self.target_model else None
        self.window = self._stepper.first if self._stepper else 1  # samples of a reach before its first target
        self._cells = tuple(self.board.cell_names())  # a distribution's cells, in the model's order
        self._detector = OnsetDetector(config.onset_detector, self.sample_rate_hz)
        self._stop_detector = StopDetector(config.stop_detector, self.sample_rate_hz)
        self.reset()

    @property
    def channels(self) -> tuple[str, ...]:
        """The IMU channels the models read, in IMU_CHANNELS order."""
        used = set(self.wrist_model.channels if self.wrist_model else ()) | set(
            self.target_model.channels if self._raw_index is not None else ())
        return tuple(c for c in IMU_CHANNELS if c in used)

    def check_stream(self, channels: tuple[str, ...], sample_rate_hz: float, source: str = "the stream") -> None:
        """Refuse, before the first prediction, a stream this model cannot be used on."""
        missing = [c for c in self.channels if c not in channels]
        if missing:
            raise StreamError(f"the model reads channels {missing} that {source} does not send; use a model trained "
                              "on a feature set the device provides (`imureach train ... --feature-set`)")
        if abs(sample_rate_hz - self.sample_rate_hz) > 0.01 * self.sample_rate_hz:
            raise StreamError(f"the model was trained at {self.sample_rate_hz:g} Hz, {source} runs at "
                              f"{sample_rate_hz:g} Hz; set the device to {self.sample_rate_hz:g} Hz or retrain")

    def set_shoulder(self, shoulder_m) -> None:
        """From the next sample on, the shoulder's place ((3,) m, board frame) in place of the
        model's estimate, or None to go back to the estimate: what a calibration or a hand-over
        tells at run time. Refused for a wrist model that does not keep the shoulder separate."""
        given = None if shoulder_m is None else tuple(float(v) for v in np.asarray(shoulder_m).reshape(-1))
        if given is not None and not (len(given) == 3 and np.isfinite(given).all()):
            raise InputError(f"shoulder_m must be three finite coordinates in m (x, y, z, board frame), got {given!r}")
        was_given = self.shoulder_m is not None and bool(np.isfinite(self.shoulder_m).all())
        self.shoulder_m = _shoulder(self.wrist_model, given)
        if was_given and given is None and self._rest_shoulder is not None:
            self._rest_shoulder.reset()  # back to the own shoulder: held from its next rest, not an old one

    def set_offset(self, offset_m) -> None:
        """From the next sample on, add ``offset_m`` ((3,) m, board frame) to every wrist estimate and
        target prediction (a person's correction to a model without a shoulder input), or None for
        none. The target model still reads the uncorrected estimates, as it did in training."""
        given = None if offset_m is None else np.asarray(offset_m, dtype=np.float64).reshape(-1)
        if given is not None and not (len(given) == 3 and np.isfinite(given).all()):
            raise InputError(f"offset_m must be three finite numbers in m (x, y, z, board frame), got {offset_m!r}")
        self.offset_m = None if given is None else given.astype(np.float32)

    @property
    def last_values(self) -> np.ndarray | None:
        """(18,) the newest sample's IMU values (None before the first)."""
        return self._last_values

    @property
    def last_torso(self) -> np.ndarray | None:
        """(9,) the newest sample's torso band reading, for a wrist model that reads it (None: absent,
        or a model that does not)."""
        return self._torso

    def new_donning(self) -> None:
        """The bands were put on again: a wrist model in the mount's frames learns their mount
        afresh from the next samples at rest (the nominal mount until then); nothing for any other."""
        if self._mount is not None:
            self._mount = MountTracker(self._mount.device)

    @property
    def mount(self) -> Mount | None:
        """The bands' mount the wrist model reads them by, as learnt so far (``Mount.fitted`` False:
        still the nominal one), a refit that was due included; None for a model that reads the
        bands as they come."""
        if self._mount is None:
            return None
        self.settle()
        return self._mount.mount

    def learn_mount(self, imu: np.ndarray) -> None:
        """(N, 18) IMU values of this donning recorded outside the stream (a calibration session's):
        their samples at rest join the mount's fit as streamed ones do, so that what is estimated from
        them reads the bands by the mount the stream will hold. Nothing for a model that reads the
        bands as they come."""
        if self._mount is None:
            return
        for values in np.asarray(imu, dtype=np.float32).reshape(-1, len(IMU_CHANNELS)):
            self._observe_mount(values)
        self.settle()

    def settle(self) -> None:
        """The work that can wait until a sample's prediction is out (the pipeline calls this after
        publishing it): a refit of the bands' mount that the sample made due. Where nobody calls it,
        the next sample does it first."""
        if self._mount is not None:
            self._count_refusal(self._mount.settle)

    @property
    def reach(self) -> int:
        """The current reach's number since the last reset (-1 before the first, onset "detect")."""
        return self._reach

    @property
    def rest_torso(self) -> np.ndarray | None:
        """(9,) the torso band at the current reach's start, which its trunk lean is measured from:
        the reach's first reading (onset "none"), or the readings' running mean while the arm was
        still before it (onset "detect"); None: no reading yet, or a model that does not read the band."""
        return None if self._lean_start is None else self._lean_start.copy()

    def wrist_estimate(self, values, shoulder_m=None, torso=None, start=None) -> np.ndarray:
        """(3,) m: the wrist model's estimate for one sample's (18,) IMU values, with ``shoulder_m``
        given (an armvec model; the origin gives the arm vector itself; None: the model's own), the
        sample's (9,) ``torso`` reading for a model that reads it (None: without it) and no offset.
        A given shoulder moves with the trunk's lean where the model estimates it: since ``start``,
        the (9,) torso reading at the reach's start (None: the current reach's, else none).
        Nothing of the predictor's state changes."""
        if self._wrist is None:
            raise StreamError("a plain LSTM has no wrist model to estimate the wrist with")
        saved, saved_torso, saved_start = self.shoulder_m, self._torso, self._lean_start
        saved_rest, self._rest_shoulder = self._rest_shoulder, None  # this sample's shoulder, not a reach's held one
        try:
            if shoulder_m is not None:
                self.set_shoulder(shoulder_m)
            elif saved is not None:
                self.shoulder_m = np.full(3, np.nan, np.float32)
            self._torso = _present(torso) if self._reads_torso else None
            if start is not None:
                self._lean_start = _present(start)
            return np.asarray(self._wrist_of(np.asarray(values, np.float32)), np.float64)
        finally:
            self.shoulder_m, self._torso, self._lean_start = saved, saved_torso, saved_start
            self._rest_shoulder = saved_rest

    def reset(self) -> None:
        """Forget the history: the next sample starts a new reach (onset "none") or waits for one."""
        self._count = 0  # samples taken since reset (filled ones included)
        self._history_start = 0  # first sample of the contiguous history
        self._reach_start: int | None = 0 if self.config.onset == "none" else None
        self._reach = 0 if self.config.onset == "none" else -1
        self._last_values: np.ndarray | None = None
        self._lean_start: np.ndarray | None = None  # (9,) the torso reading the trunk's lean is measured from
        self._held: np.ndarray | None = None
        self._last_target: np.ndarray | None = None
        self._held_extras: tuple[np.ndarray, ...] = ()  # the distribution with the held target
        self._last_extras: tuple[np.ndarray, ...] = ()
        self._detector.reset()
        self._stop_detector.reset()
        self._last_stop_m: np.ndarray | None = None  # (3,) m, the hand's place at the last reach's stop
        if self._board_lean is not None:
            self._board_lean.reset()
        if self._rest_shoulder is not None:
            self._rest_shoulder.reset()
        self._restart_target()

    def step(self, sample: ImuSample) -> Prediction:
        started = time.perf_counter()
        flags: set[str] = set()
        if self._reads_torso and not self._take_torso(sample.torso):
            flags.add("no_torso")
        if sample.lost_before:
            flags.add("gap")
            if self._bridge(sample.values, sample.lost_before):
                flags.add("filled")
        if self._reads_torso:  # the trunk's lean is measured from it, and self-calibration compares stances by it
            self._follow_lean_start()
        wrist, onset = self._take(sample.values)
        if onset:
            flags.add("onset")
            self._held = self._last_target = None
        if self._detector.moving:
            flags.add("moving")
        if self._stop_detector.stopped:
            flags.add("stopped")
        target = self._predict_target()
        if self._held is not None:
            flags.add("held")
        wrist, target = _finite_or_none(wrist), _finite_or_none(target)
        distribution = None if target is None else self._distribution()
        if self.offset_m is not None:
            wrist = None if wrist is None else wrist + self.offset_m
            target = None if target is None else target + self.offset_m
            distribution = None if distribution is None else distribution.shifted(self.offset_m)
        if (wrist is None and self._wrist is not None) or (target is None and self._target_due()):
            flags.add("nonfinite")
            self.counters["nonfinite_predictions"] += 1
        return Prediction(
            received_s=sample.received_s, seq=sample.seq, device_time_s=sample.device_time_s,
            wrist_m=wrist, target_m=target, reach=self._reach, reach_samples=self._reach_samples(),
            compute_s=time.perf_counter() - started, flags=frozenset(flags), distribution=distribution,
            stops=self._stop_detector.stops,
        )

    def _take_torso(self, torso: np.ndarray | None) -> bool:
        """Keep the sample's torso reading for the wrist model (samples filled before it take it too);
        False, counted, where it has none (None, or NaN: its two-band path)."""
        present = torso is not None and bool(np.isfinite(torso).all())
        self._torso = np.asarray(torso, dtype=np.float32) if present else None
        if not present:
            self.counters["no_torso_samples"] += 1
            if self._torso_was_there:
                self.counters["torso_gaps"] += 1
            if torso is None and not self._told_two_band:  # a two-band stream: said once
                self._told_two_band = True
                log.warning("the wrist model reads the torso band, but this stream has none: predicting on its "
                            "two-band path (counted in no_torso_samples)")
        self._torso_was_there = present
        return present

    def _follow_lean_start(self) -> None:
        """The reading the trunk's lean is measured from: the reach's first with the torso (onset
        "none"), or, with onset detection, the readings' running mean while the arm is still,
        held while it moves."""
        if self._torso is None:
            return
        if self._lean_start is None:
            self._lean_start = self._torso.copy()
        elif self.config.onset == "detect" and not self._detector.moving:
            self._lean_start += np.float32(LEAN_START_WEIGHT) * (self._torso - self._lean_start)

    def warm(self) -> None:
        """Run the models once on the latest inputs and discard the result: no state changes, but
        the next sample finds the weights in cache."""
        if self._last_values is None:
            return
        if self._wrist is not None:
            self._wrist(*self._wrist_inputs(self._last_values))
        if self._stepper is not None:
            self._stepper.warm()

    def _bridge(self, values: np.ndarray, lost: int) -> bool:
        """Interpolate short gaps (True); after a longer one the history is no longer contiguous."""
        if self._last_values is not None and lost <= self.config.max_fill_samples:
            for k in range(1, lost + 1):
                self._take(self._last_values + (values - self._last_values) * (k / (lost + 1)), filled=True)
            return True
        self._history_start = self._count
        self._lean_start = None  # the reach (onset none) or the rest (detect) begins again after the gap
        self._stop_detector.reset()  # nor whether the reach ended in it
        if self._board_lean is not None:
            self._board_lean.reset()  # whether the hand stayed still through the gap is not known
        if self._rest_shoulder is not None:
            self._rest_shoulder.reset()  # the rest before the next reach, as after a reset
        self._held = self._last_target = None
        if self._reach_start is not None:
            self._reach_start = self._count if self.config.onset == "none" else None
        self._detector.reset()
        self._restart_target()
        return False

    def _restart_target(self) -> None:
        """The history is broken: the target model forgets it, and starts a reach with the next sample
        if one starts there (onset "none")."""
        if self._stepper is not None:
            self._stepper.reset()
            if self._reach_start is not None:
                self._stepper.start(0)

    def _take(self, values: np.ndarray, filled: bool = False) -> tuple[np.ndarray | None, bool]:
        """Push one sample into the history; returns its wrist estimate and whether it confirmed an
        onset. A ``filled`` one (interpolated over a gap) is no evidence of where the reach ended:
        the stop is judged from the samples that came."""
        values = np.asarray(values, dtype=np.float32)
        if self._mount is not None:
            self._observe_mount(values)
        wrist = self._wrist_of(values) if self._wrist is not None else None
        unleaned = wrist  # the stop reads the hand's place before the board's lean moves it at rest
        quiet = quiet_sample(values)
        if self._board_lean is not None:
            self._board_lean.observe_quiet(quiet)
            wrist = self._with_board_lean(wrist)
        if self._stepper is not None:
            raw = values[self._raw_index] if self._raw_index is not None else None
            self._stepper.push(assemble_inputs(self._target_config, raw, wrist))
        onset = False
        if self.config.onset == "detect":
            ago = self._detector.update(values)
            if ago is not None:
                onset = True
                self._reach += 1
                self._reach_start = max(self._history_start, self._count - ago - self._pre_samples)
                if self._stepper is not None:
                    self._stepper.start(self._count + 1 - self._reach_start)  # this sample included
                self._stop_detector.reset(returning=self._returning(unleaned))
        if self._reach_start is not None and not filled:
            self._stop_detector.update(quiet, None if unleaned is None else float(unleaned[1]))
            if self._stop_detector.stopped and unleaned is not None and np.isfinite(unleaned).all():
                self._last_stop_m = unleaned
        self._count += 1
        self._last_values = values
        return wrist, onset

    def _returning(self, wrist: np.ndarray | None) -> bool:
        """Whether a reach that begins with the hand at ``wrist`` (m) is the way back from the last
        reach's end: it begins within StopConfig.return_m of where that one stopped (only the reach
        right after a stop can be)."""
        last, self._last_stop_m = self._last_stop_m, None
        limit = self.config.stop_detector.return_m
        if limit is None or last is None or wrist is None:
            return False
        return bool(np.linalg.norm(wrist - last) < limit)  # NaN: no

    def _observe_mount(self, values: np.ndarray) -> None:
        """The sample joins the mount's fit (after any refit still due)."""
        self._count_refusal(lambda: self._mount.observe(values))

    def _count_refusal(self, work) -> None:
        """Run the tracker's ``work``; refits that keep refusing are counted and said once."""
        refused = self._mount.refused
        work()
        if self._mount.refused > refused:
            self.counters["mount_refused"] += 1
            if self._mount.refused == MOUNT_REFUSALS_TOLD:
                log.warning("the bands' readings at rest do not agree on one mount (%d poses): a band other than the "
                            "one the model was trained with, or one worn otherwise than firmware/README.md says; "
                            "reading them by the nominal mount (counted in mount_refused)", self._mount.statistic.poses)

    def _wrist_of(self, values: np.ndarray) -> np.ndarray:
        """(3,) m: the wrist model's estimate for one sample, its arm vector scaled by ``arm_scale``;
        a given (or held) shoulder moved by the trunk's lean where the model estimates it."""
        lean = self._trunk_lean()
        if self.arm_scale == 1.0 and self._rest_shoulder is None:
            wrist = self._wrist(*self._wrist_inputs(values))[0][0]
            return wrist if lean is None else wrist + lean
        sample = self._wrist_inputs(values)[0]
        arm = self._wrist(sample, np.zeros((1, 3), np.float32))[0][0]  # the shoulder at the origin: the arm vector
        shoulder = self.shoulder_m
        if not np.isfinite(shoulder).all():  # the model's own shoulder
            shoulder = self._wrist(sample, shoulder[None])[0][0] - arm
            if self._rest_shoulder is not None:
                shoulder = self._hold_own(shoulder, arm)
        if lean is not None:
            shoulder = shoulder + lean
        return shoulder + np.float32(self.arm_scale) * arm

    def _hold_own(self, shoulder: np.ndarray, arm: np.ndarray) -> np.ndarray:
        """The own shoulder held through the reach: its mean over the reach's first samples (onset
        "none"), or while the arm is still and not held out to the board (onset "detect": a hold at
        the board is no rest); the sample's own until there is a rest to hold."""
        rest = self._rest_shoulder
        if self.config.onset == "none":
            at_rest = self._reach_samples() < rest.samples
        else:
            at_rest = not self._detector.moving and not self._at_board(shoulder, arm)
        if at_rest:
            rest.add(shoulder)
        return shoulder if rest.mean_m is None else rest.mean_m

    def _at_board(self, shoulder: np.ndarray, arm: np.ndarray) -> bool:
        """Whether the board's lean would move this sample's wrist (the hand held out to it)."""
        if self._board_lean is None:
            return False
        offset = self._output_offset()
        wrist = shoulder + offset + np.float32(self.arm_scale) * arm
        return board_point(shoulder + offset, wrist, self.board, self._board_lean.config,
                           self._arm_length_m()) is not None

    def lean_along_arm(self, shoulder_m, wrist_m, arm_m, scale: float) -> np.ndarray:
        """(3,) m: the trunk's lean a known wrist shows from where the shoulder stood at the reach's
        start, for the model's arm vector ``arm_m`` (at scale 1) read at ``scale``
        (imureach.models.armvec.board_lean.lean_along_arm; the arm's extension judged as the board's
        lean judges it, the arm vector against the model's arm); zeros where this stream adds no
        board's lean (trunk_lean off), since its estimates then keep the given shoulder all through
        the reach."""
        if self._board_lean is None:
            return np.zeros(3)
        arm_length = None if self._model_arm_m is None else scale * self._model_arm_m
        return lean_along_arm(shoulder_m, wrist_m, scale * np.asarray(arm_m), self._board_lean.config, arm_length)

    def _fixed_shoulder(self) -> np.ndarray | None:
        """(3,) m: the shoulder a reach keeps, which the trunk's lean moves: the given one, or the
        own one held (hold_shoulder) once it has a rest; None: the model's own of each sample."""
        if self.shoulder_m is not None and np.isfinite(self.shoulder_m).all():
            return self.shoulder_m
        return None if self._rest_shoulder is None else self._rest_shoulder.mean_m

    def _with_board_lean(self, wrist: np.ndarray | None) -> np.ndarray | None:
        """The wrist of a given (or held) shoulder moved onto the board's plane once the hand has
        stopped, where no torso band's lean was added (the stream's own samples only: a
        calibration's estimate, wrist_estimate, is the shoulder plus the arm vector). The plane is
        the board's: the offset the sample's outputs get is added for it and taken off again."""
        shoulder = self._fixed_shoulder()
        if wrist is None or shoulder is None or self._torso_lean_at_hand() or self._board_lean.weight() == 0.0:
            return wrist
        offset = self._output_offset()
        shifted = wrist + offset
        moved = self._board_lean.wrist(shoulder + offset, shifted, self._arm_length_m())
        return wrist if moved is shifted else (moved - offset).astype(np.float32)

    def _output_offset(self) -> np.ndarray:
        """(3,) float32 m: the offset the sample's outputs get (zero: none)."""
        return np.zeros(3, np.float32) if self.offset_m is None else self.offset_m.astype(np.float32)

    def _arm_length_m(self) -> float | None:
        """m: the person's upper arm + forearm as the model has it (_model_arm_m) times the arm scale."""
        return None if self._model_arm_m is None else self.arm_scale * self._model_arm_m

    @property
    def leans_by_torso(self) -> bool:
        """Whether a sample's trunk lean comes from the torso band where it has a reading (a wrist
        model that reads the band and estimates the lean, trunk_lean on), not from the board."""
        return self._lean is not None and self._reads_torso

    def _torso_lean_at_hand(self) -> bool:
        """Whether the current sample's lean comes from the torso band: an estimator, its reading and
        the reading it is measured from."""
        return self._lean is not None and self._torso is not None and self._lean_start is not None

    def _trunk_lean(self) -> np.ndarray | None:
        """(3,) m: the trunk's lean since the reach's start, for a given (or held) shoulder; None where
        there is none to add (the model's own shoulder of each sample, no estimator, no torso
        reading or start)."""
        if not self._torso_lean_at_hand() or self._fixed_shoulder() is None:
            return None
        return self._lean.predict(self._torso, self._lean_start).astype(np.float32)

    def set_arm_scale(self, scale: float) -> None:
        """From the next sample on, the arm vector times ``scale``: a person whose arm is ``scale``
        times as long as the model's training arm (upper arm + forearm). Only for a wrist model that
        keeps the shoulder apart (kind armvec); 1 for none."""
        if not (isinstance(scale, (int, float)) and 0.5 <= scale <= 2.0):
            raise InputError(f"arm_scale must be a number from 0.5 to 2 (their arm over the model's), got {scale!r}")
        if scale != 1.0 and self.shoulder_m is None:
            raise StreamError("an arm scale needs a wrist model that keeps the arm vector apart (kind armvec)")
        self.arm_scale = float(scale)

    def _wrist_inputs(self, values: np.ndarray) -> tuple[np.ndarray, ...]:
        """The wrist graph's inputs for a sample: (1, C) values (then the body, then the torso's
        features where the model reads them), then the (1, 3) m shoulder if it takes one."""
        if self._mount is not None:
            values = self._mount.canonical(values)
        sample = values[self._wrist_index][None]
        if self.body_m is not None:
            sample = np.concatenate([sample, self.body_m[None]], axis=1)
        if self._reads_torso:
            sample = with_torso(sample, None if self._torso is None else self._torso[None])
        return (sample,) if self.shoulder_m is None else (sample, self.shoulder_m[None])

    def _reach_samples(self) -> int:
        return 0 if self._reach_start is None else self._count - self._reach_start

    def _target_due(self) -> bool:
        return self._stepper is not None and self._reach_samples() >= self.window

    def _predict_target(self) -> np.ndarray | None:
        if not self._target_due():
            return None
        if self._held is not None:
            return self._held
        if self._hold_after is not None and self._reach_samples() > self._hold_after and self._last_target is not None:
            self._held, self._held_extras = self._last_target, self._last_extras
            return self._held
        target = self._stepper.predict()
        if np.isfinite(target).all():
            self._last_target = target  # only a finite target is ever held
            self._last_extras = self._stepper.extras()
        return target

    def _distribution(self) -> CellDistribution | None:
        """The current target's distribution, for a model that gives one (finite), else None."""
        extras = self._held_extras if self._held is not None else self._last_extras
        if len(extras) != 3 or not all(np.isfinite(e).all() for e in extras):
            return None
        return CellDistribution(self._cells, *extras)


def _split(checkpoint: Checkpoint) -> tuple[Checkpoint | None, Checkpoint | None]:
    """(target model, wrist model) of a checkpoint, by its kind's family."""
    return (None, checkpoint) if checkpoint.family == WRIST else (checkpoint, checkpoint.wrist)


def _shoulder(wrist: Checkpoint | None, given: tuple[float, float, float] | None) -> np.ndarray | None:
    """(3,) float32 m: the shoulder the wrist graph takes (``given``, else NaN: the model's own
    estimate); None for a model without a shoulder input, which refuses one given."""
    if wrist is None or not model_kind(wrist.kind).takes_shoulder:
        if given is not None:
            model = wrist.kind if wrist is not None else "plain LSTM"
            raise StreamError(f"a shoulder was given, but the {model} model does not keep the shoulder "
                              "separate; drop --shoulder, or use an armvec wrist model "
                              "(`imureach train wrist --kind armvec`)")
        return None
    return np.full(3, np.nan, np.float32) if given is None else np.asarray(given, dtype=np.float32)


def _model_arm_m(wrist: Checkpoint | None, body_m: np.ndarray | None) -> float | None:
    """m: the upper arm + forearm the wrist model has: the body a model with body inputs reads (given,
    else its reference body), else its training body's. None for a checkpoint that records no
    training body: the board's lean then checks no extension (a rest pose held out in front of the
    body may then be taken for a reach's end)."""
    if body_m is not None:
        return float(body_m[1] + body_m[2])
    metrics = wrist.metrics if wrist is not None and isinstance(wrist.metrics, dict) else {}
    trained = metrics.get("training_body_m")
    return float(trained[1] + trained[2]) if trained else None


def _body(wrist: Checkpoint | None, given: tuple[float, float, float] | None) -> np.ndarray | None:
    """(3,) float32 m: the body the wrist model reads after its channels (``given``, else its
    reference body); None for a model without body inputs, which refuses one given."""
    reference = reference_body(wrist.model) if wrist is not None else None
    if reference is None:
        if given is not None:
            model = wrist.kind if wrist is not None else "plain LSTM"
            raise StreamError(f"a body was given, but the {model} model has no body inputs; drop --body, or "
                              "use a wrist model trained with them (`imureach train wrist --kind armvec "
                              "--body-inputs`)")
        return None
    return np.asarray(reference if given is None else given, dtype=np.float32)


def _stepper(target: Checkpoint, config: PredictorConfig, lookback: int) -> Stepper:
    """The target model online: its kind's stepper on the chosen runtime."""
    run = make_runtime(config.runtime, target, target.path, config.onnx_threads)
    n_inputs = int(target.model.input_mean.numel())
    return model_kind(target.kind).stepper(run, target.model.config, n_inputs, lookback)


def _present(torso) -> np.ndarray | None:
    """(9,) float32 torso reading, or None where there is none (None, NaN or infinity)."""
    if torso is None:
        return None
    torso = np.asarray(torso, np.float32)
    return torso if np.isfinite(torso).all() else None


def _finite_or_none(position: np.ndarray | None) -> np.ndarray | None:
    """A model's output, or None where it holds NaN or infinity (diverged weights, extreme inputs)."""
    return position if position is not None and np.isfinite(position).all() else None


def _indices(channels: tuple[str, ...]) -> np.ndarray:
    return np.array([IMU_CHANNELS.index(c) for c in channels])
