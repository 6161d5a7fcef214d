"""The rendezvous study, in simulated time at the prediction rate.

Each simulated reach plays, sample by sample, through the streaming predictor into the
planner. The predictive robot starts at the first target prediction and retargets on every new
one (with a model that gives a distribution over the cells, to the commit policy's goal, and once
the stream says the motion is over, to the wrist estimates' mean since: imureach.robot.commit, as
the live robot does); the reactive robot (same arm, same planner) gets a goal only once the hand
has stopped: the mean of the streaming wrist estimates since the simulator's true motion end. A
trial succeeds when the robot's hand comes within ``success_mm`` of the true wrist (motion
capture) at some time in the window ``window_s`` after the person's motion ends;
the waiting time is the time from the motion's end until then (0 if the robot is already there).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from imureach.calibration.online import OnlineConfig
from imureach.errors import InputError
from imureach.robot.commit import CommitConfig, CommitPolicy, from_prediction
from imureach.robot.panda import Panda
from imureach.robot.planner import PlannerConfig, RendezvousPlanner
from imureach.robot.trials import PAPER_SUCCESS
from imureach.sim.reaches import SESSIONS, Reaches
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample

ROBOTS = ("predictive", "reactive")
# a study episode's first samples, before the motion's onset (0.1-0.5 s in): the torso band at rest,
# which self-calibration compares with the stance's (calibration.apply.OnlineCorrection.reach_started)
REST_S = 0.1


@dataclass(frozen=True)
class StudyConfig:
    reaches: int = 15  # per participant (the paper's count)
    participants: tuple[str, ...] = ("p1", "p2", "p3")
    seed: int = 2000  # reaches apart from the training campaign (seed 0) and the device's (1000)
    success_mm: float = 60.0  # the paper's criterion
    window_s: float = 1.0  # how long after the motion ends the robot may take to arrive
    runtime: str = "torch"
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    # "estimate": the wrist model's own shoulder; "known": each reach's true shoulder (its place at
    # the reach's first sample, from motion capture), standing in for a calibration; "tracked":
    # the true shoulder at every sample (the stance and the trunk's lean during the reach), a
    # perfect shoulder tracker's bound; both only for a wrist model that keeps the shoulder
    # separate (kind armvec)
    shoulder: str = "estimate"
    # "handover": each participant's reaches are one session, in order, the person keeping a
    # stance for a block of reaches; "shuffled": reaches picked at random from up to three
    # donnings, a new stance every reach (imureach.sim.reaches.study_campaign)
    session: str = "handover"
    touches: int = 0  # calibration touches before the session (imureach.robot.handover)
    self_calibrate: bool = False  # learn from every hand-over during the session
    contact_mm: float = 150.0  # the robot this close to the hand: the person closes the gap, a hand-over
    grasp_noise_mm: float = 10.0  # the wrist's scatter about the robot's hand at a hand-over, per axis
    # where the touches' correction lives (imureach.calibration.profile): "offset" on the model's
    # estimates (None: the default), or "shoulder", the shoulder's place given (an armvec model).
    # Hand-overs correct an armvec model's shoulder, any other model's offset (robot.handover)
    correction: str | None = None
    # each participant's measures (height, arm lengths), as a lab takes them before a session,
    # correct an armvec model: its arm vector scaled to their arm, its shoulder moved to their
    # height (imureach.calibration.apply.profile_from_body)
    measured_body: bool = False
    # without measures, the touches measure the person's body (arm scale, height in the training
    # body's proportions) instead of giving their mean offset (imureach.calibration.apply.fit_profile)
    fit_body: bool = False
    commit: CommitConfig = field(default_factory=CommitConfig)  # acting on a distribution (robot.commit)
    online: OnlineConfig = field(default_factory=OnlineConfig)  # how hand-overs correct (self_calibrate)
    # the participants wear the third band, on the sternum: its readings travel with every sample
    # (the arm's are those of the same reaches without it), for a wrist model that reads it
    torso: bool = False
    # a given shoulder (calibration, hand-overs, "known") moves with the trunk's lean: the torso
    # band's where the wrist model estimates it, else the board's at the reach's end
    # (PredictorConfig.trunk_lean); never "tracked"'s
    trunk_lean: bool = True
    # the model's own shoulder held through each reach from its rest (PredictorConfig.hold_shoulder)
    hold_shoulder: bool = False

    def __post_init__(self) -> None:
        if self.reaches < 1:
            raise InputError(f"reaches must be at least 1, got {self.reaches}")
        unknown = [p for p in self.participants if p not in PAPER_SUCCESS]
        if unknown or not self.participants:
            raise InputError(f"unknown participant {(unknown or [''])[0]!r}: use one of {sorted(PAPER_SUCCESS)}")
        if self.success_mm <= 0 or self.window_s <= 0:
            raise InputError("success_mm and window_s must be positive")
        if self.shoulder not in SHOULDERS:
            raise InputError(f"shoulder must be one of {', '.join(SHOULDERS)}, got {self.shoulder!r}")
        if self.session not in SESSIONS:
            raise InputError(f"session must be one of {', '.join(SESSIONS)}, got {self.session!r}")
        if self.touches < 0:
            raise InputError(f"touches must be 0 or more, got {self.touches}")
        if self.shoulder != "estimate" and (self.touches or self.self_calibrate):
            raise InputError(f"a {self.shoulder} shoulder leaves nothing to calibrate: drop "
                             f"--shoulder-{self.shoulder}, or the touches and self-calibration")
        if self.contact_mm <= 0 or self.grasp_noise_mm < 0:
            raise InputError("contact_mm must be positive and grasp_noise_mm not negative")


SHOULDERS = ("estimate", "known", "tracked")


@dataclass(frozen=True)
class Trial:
    """One reach with one robot. Times in s from the episode's first sample; distances in mm."""

    participant: str
    reach: int
    robot: str
    cell: str
    motion_end_s: float
    start_s: float | None  # the robot's first goal (None: never moved)
    success: bool
    wait_s: float | None  # None: not within success_mm in the window
    final_mm: float  # at the end of the window
    closest_mm: float  # within the window
    target_error_mm: float | None  # the trial's last target prediction to the true final wrist (predictive only)
    q: np.ndarray  # (K, 7) rad, the robot's joints after each control cycle
    tcp_m: np.ndarray  # (K, 3) the robot's hand at each cycle, board frame
    goal_m: np.ndarray  # (K, 3) the goal being driven to (NaN before the first)
    predicted_m: np.ndarray  # (K, 3) the newest target prediction (NaN before the first)
    stance: int = 0  # the stance block the reach was made in (Reaches.stance_block)
    in_stance: int = 0  # reaches before it in that block
    learned: bool = False  # its hand-over updated the correction (self-calibration; predictive only)
    committed_s: float | None = None  # when the robot first committed to a cell (a distribution's; predictive)
    committed_cell: str | None = None  # the cell it was committed to at the end (None: none)

    def to_dict(self) -> dict:
        keys = ("participant", "reach", "robot", "cell", "motion_end_s", "start_s", "success", "wait_s",
                "final_mm", "closest_mm", "target_error_mm", "stance", "in_stance", "learned", "committed_s",
                "committed_cell")
        return {k: _plain(getattr(self, k)) for k in keys}


def _plain(value):
    if isinstance(value, (float, np.floating)):
        return round(float(value), 4)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


@dataclass(frozen=True)
class Streamed:
    """One reach through the predictor: (T, 3) m target predictions (NaN before the first), wrist
    estimates, and the goals the commit policy takes from them (the targets, for a model without
    a distribution); the cell committed to at each sample (None: none)."""

    targets: np.ndarray
    wrists: np.ndarray
    aims: np.ndarray
    committed: list[str | None]

    @classmethod
    def of(cls, targets: np.ndarray, wrists: np.ndarray) -> "Streamed":
        """Predictions without a distribution: the robot aims at the targets."""
        return cls(targets, wrists, targets, [None] * len(targets))


def stream_predictions(predictor: StreamingPredictor, imu: np.ndarray, rate_hz: float,
                       commit: CommitConfig = CommitConfig(), torso: np.ndarray | None = None,
                       shoulder_m: np.ndarray | None = None) -> Streamed:
    """One reach, sample by sample, from a fresh reach; ``torso``: its (T, 9) sternum band's
    readings (None: a two-band set); ``shoulder_m``: (T, 3) m, the shoulder given at each sample
    (a row of NaN keeps the one before; None: as the predictor has it)."""
    predictor.reset()
    policy = CommitPolicy(commit)
    targets = np.full((len(imu), 3), np.nan)
    wrists, aims = targets.copy(), targets.copy()
    committed: list[str | None] = [None] * len(imu)
    for k, values in enumerate(imu):
        if shoulder_m is not None and np.isfinite(shoulder_m[k]).all():
            predictor.set_shoulder(shoulder_m[k])
        sternum = None if torso is None else torso[k]
        prediction = predictor.step(ImuSample(values=values, received_s=k / rate_hz, seq=k, torso=sternum))
        aim = policy.goal(prediction.target_m, from_prediction(prediction.distribution), prediction.wrist_m,
                          "stopped" in prediction.flags, prediction.stops)
        if aim is not None:
            aims[k] = aim
        if prediction.target_m is not None:
            targets[k] = prediction.target_m
            committed[k] = policy.committed
        if prediction.wrist_m is not None:
            wrists[k] = prediction.wrist_m
    return Streamed(targets, wrists, aims, committed)


def goals_for(robot: str, targets: np.ndarray, wrists: np.ndarray, motion_end_s: float, rate_hz: float,
              cycles: int) -> list[np.ndarray | None]:
    """The goal handed to the planner at each control cycle (None: nothing new)."""
    goals: list[np.ndarray | None] = [None] * cycles
    samples = len(targets)
    if robot == "predictive":
        for k in range(min(samples, cycles)):
            if np.all(np.isfinite(targets[k])):
                goals[k] = targets[k]
        return goals
    still = int(np.ceil(motion_end_s * rate_hz))  # the first sample after the hand stopped
    for k in range(still, cycles):
        seen = wrists[still:min(k, samples - 1) + 1]
        if len(seen):
            goals[k] = seen.mean(axis=0)
    return goals


def run_trial(planner: RendezvousPlanner, robot: str, reaches: Reaches, e: int, streamed: Streamed,
              config: StudyConfig) -> Trial:
    rate = reaches.sample_rate_hz
    motion_end = float(reaches.motion_end_s[e])
    cycles = int(np.ceil((motion_end + config.window_s) * rate))
    goals = goals_for(robot, streamed.aims, streamed.wrists, motion_end, rate, cycles)
    planner.reset()
    q, tcp, goal_path, start = np.zeros((cycles, 7)), np.zeros((cycles, 3)), np.full((cycles, 3), np.nan), None
    for k in range(cycles):
        if goals[k] is not None and planner.set_target(goals[k]) and start is None:
            start = k / rate
        state = planner.step()
        q[k], tcp[k] = state.q, state.tcp_m
        if state.goal_m is not None:
            goal_path[k] = state.goal_m
    trial = _score(reaches, e, robot, q, tcp, goal_path, streamed.targets, start, config)
    if robot != "predictive":
        return trial
    shown = streamed.committed[:cycles]
    first = next((k for k, cell in enumerate(shown) if cell is not None), None)
    return dataclasses.replace(trial, committed_s=None if first is None else first / rate,
                               committed_cell=shown[-1] if shown else None)


def _score(reaches: Reaches, e: int, robot: str, q: np.ndarray, tcp: np.ndarray, goal_path: np.ndarray,
           targets: np.ndarray, start: float | None, config: StudyConfig) -> Trial:
    rate = reaches.sample_rate_hz
    cycles = len(tcp)
    times = (np.arange(cycles) + 1) / rate  # the state after cycle k
    # the wrist at those times: sample k + 1 (sample k is at k / rate), held after the episode
    wrist = reaches.wrist[e][np.minimum(np.arange(cycles) + 1, reaches.wrist.shape[1] - 1)]
    distance = 1000 * np.linalg.norm(tcp - wrist, axis=1)
    motion_end = float(reaches.motion_end_s[e])
    window = times >= motion_end
    close = window & (distance <= config.success_mm)
    wait = None if not close.any() else float(times[np.argmax(close)] - motion_end)  # >= 0: close is in the window
    predicted = np.full((cycles, 3), np.nan)
    n = min(cycles, len(targets))
    predicted[:n] = targets[:n]
    predicted = _carry_forward(predicted)
    sent = targets[:cycles][np.isfinite(targets[:cycles, 0])]  # the predictions made before the trial ended
    last = sent[-1] if robot == "predictive" and len(sent) else None  # the reactive robot is sent no prediction
    error = None if last is None else float(1000 * np.linalg.norm(last - reaches.wrist[e, -1]))
    return Trial(reaches.participant, e, robot, str(reaches.cells[e]), motion_end, start, bool(close.any()), wait,
                 float(distance[-1]), float(distance[window].min()), error, q, tcp, goal_path, predicted)


def _carry_forward(values: np.ndarray) -> np.ndarray:
    out = values.copy()
    for k in range(1, len(out)):
        if not np.isfinite(out[k, 0]):
            out[k] = out[k - 1]
    return out


def run_participant(predictor: StreamingPredictor, planner: RendezvousPlanner, reaches: Reaches,
                    config: StudyConfig, progress=None, checkpoint=None, profile=None, view=None) -> list[Trial]:
    """Every reach of ``reaches`` after the first ``config.touches`` (the calibration's), in order;
    ``checkpoint`` (the predictor's) is needed to calibrate; ``profile``: the participant's own,
    in place of touches; ``view``: each reach and its trials drawn in 3-D as they are played
    (imureach.viz.rerun_study.StudyView), or None."""
    from imureach.calibration.apply import OnlineCorrection, profile_from_body
    from imureach.robot.handover import calibrate, contact_of

    if checkpoint is None and (config.touches or config.self_calibrate or config.measured_body or profile):
        raise InputError("calibrating a participant needs the predictor's checkpoint: pass checkpoint=")
    space = config.correction
    body = participant_measures(reaches.participant) if config.measured_body else None
    if config.touches:
        profile = calibrate(predictor, checkpoint, reaches, config.touches, space, body, config.fit_body)
    elif profile is None and body is not None:
        profile = profile_from_body(checkpoint, reaches.participant, body, space)
    calibrating = profile is not None or config.self_calibrate
    learner = OnlineCorrection(predictor, checkpoint, profile, config.online) if calibrating else None
    reaches = reaches.drop_first(config.touches)
    rng = np.random.default_rng(config.seed)
    blocks = reaches.stance_block()
    trials = []
    for e in range(len(reaches)):
        if reaches.donning is not None and e and reaches.donning[e] != reaches.donning[e - 1]:
            predictor.new_donning()  # the bands were taken off and put on again between these reaches
        if config.shoulder != "estimate":  # in place of a calibrated place: no offset on top (the arm scale stays)
            predictor.set_offset(None)
            predictor.set_shoulder(reaches.shoulder[e, 0])
        torso = None if reaches.torso is None else reaches.torso[e]
        if learner is not None and torso is not None:  # the episode begins at rest
            learner.reach_started(torso[:max(1, round(REST_S * reaches.sample_rate_hz))])
        tracked = reaches.shoulder[e] if config.shoulder == "tracked" else None
        streamed = stream_predictions(predictor, reaches.imu[e], reaches.sample_rate_hz, config.commit, torso, tracked)
        place = {"stance": int(blocks[e]), "in_stance": int(e - np.argmax(blocks == blocks[e]))}
        played = []
        for robot in ROBOTS:
            trial = dataclasses.replace(run_trial(planner, robot, reaches, e, streamed, config), **place)
            if robot == "predictive" and config.self_calibrate:
                contact = contact_of(reaches, e, trial.tcp_m, config.contact_mm, config.grasp_noise_mm, rng)
                held = None if contact is None else hold_before(contact.sample, reaches.sample_rate_hz)
                sternum = None if contact is None or reaches.torso is None else reaches.torso[contact.reach][held]
                learned = contact is not None and learner.learn(
                    contact.label_m, reaches.imu[contact.reach][held], sternum).accepted
                trial = dataclasses.replace(trial, learned=learned)
            played.append(trial)
        trials += played
        if view is not None:
            view.log_reach(reaches, e, streamed.targets, streamed.wrists, played, planner.panda)
        if progress is not None:
            progress.update(1)
    return trials


def hold_before(sample: int, rate_hz: float) -> slice:
    """The samples of a hand-over's hold up to ``sample``: the hand rests at the robot's as it takes
    hold, so its estimate is averaged over them, as a calibration touch's is (calibration.fit.HOLD_S)."""
    from imureach.calibration.fit import HOLD_S

    return slice(max(0, sample - max(1, round(HOLD_S * rate_hz)) + 1), sample + 1)


def participant_measures(name: str) -> tuple[float, float, float]:
    """The paper's participant ``name``'s height, upper arm and forearm, m, as a lab measures them."""
    from imureach.models.body import body_of
    from imureach.sim.config import PAPER_PARTICIPANTS

    return tuple(float(v) for v in body_of(PAPER_PARTICIPANTS[name]))


def make_robot(config: StudyConfig) -> RendezvousPlanner:
    return RendezvousPlanner(Panda(), config.planner)


def make_predictor(checkpoint, config: StudyConfig, body_m: tuple[float, float, float] | None = None
                   ) -> StreamingPredictor:
    """Reaches start at the episode's first sample, as the models were trained (onset none);
    ``body_m``: the participant's body, for a wrist model with body inputs."""
    lean = config.trunk_lean and config.shoulder != "tracked"  # a tracked shoulder has its lean already
    return StreamingPredictor(checkpoint, PredictorConfig(runtime=config.runtime, onset="none", body_m=body_m,
                                                          trunk_lean=lean, hold_shoulder=config.hold_shoulder))
