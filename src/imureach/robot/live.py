"""``imureach robot``: the planner as its own process on the prediction stream, in real time.

Each control cycle (60 Hz by default) takes every message that arrived since the last one,
keeps the newest target prediction, retargets, advances the trajectory one cycle and logs the
robot's state. A new reach (a motion onset; where its message was lost or the stream marks none, a
new reach number or a reach time that went back) sends the robot back home to wait for its prediction.
A prediction that carries a distribution over the cells (imureach.prediction/2 on, from a cell-posterior
model) is acted on by the commit policy (imureach.robot.commit); any other drives to its target.
No message, however built, stops the loop: one that cannot be used is skipped and counted, and
the log holds only what the robot took (the target it accepted), so each line stays small.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from threading import Event
from typing import Protocol

import numpy as np

from imureach.robot.commit import CommitConfig, CommitPolicy, from_message
from imureach.robot.planner import TOWARDS_ROBOT, PlannerConfig, RobotState
from imureach.robot.workspace import sane_position
from imureach.stream.contact import contact_message
from imureach.stream.listen import Listener, point, real
from imureach.stream.wire import CONTACT_TOPIC, DEFAULT_ADDRESS, STATE_TOPIC, Publisher


@dataclass(frozen=True)
class LiveConfig:
    sub: str = DEFAULT_ADDRESS
    log: Path | None = None  # JSON lines, one per control cycle
    pub: str | None = None  # ZeroMQ PUB address for the state, topic imureach.robot (JSON)
    duration_s: float | None = None  # stop after this long (None: until stopped)
    # publish a contact (topic imureach.contact, on ``pub``) once per reach when the hand has been
    # held at the rendezvous point this long: a stand-in for a hand-over detector (a gripper switch,
    # the arm's external force), for a person who completes each hand-over at the robot's hand.
    # None: no contacts
    contact_after_s: float | None = None
    arrived_m: float = 0.01  # the hand this close to the goal, and still, is there
    commit: CommitConfig = CommitConfig()  # when a distribution's cell is taken as the goal


def state_record(state: RobotState, accepted: dict, counters: Counter) -> dict:
    """One log line: the robot's state, the target it took (``target_m``, null after an onset
    or before any: the stopped hand's place, a committed cell's mean, or the prediction's target),
    the cell it committed to (``committed``, null while none), whether it drives to the stopped
    hand (``at_stop``) and the newest prediction's reach: numbers and a cell name only, whatever
    was received."""
    def rounded(values) -> list[float] | None:
        return None if values is None else [round(float(v), 6) for v in values]

    return {"time_s": round(state.time_s, 6), "q": rounded(state.q), "dq": rounded(state.dq),
            "ddq": rounded(state.ddq), "tcp_m": rounded(state.tcp_m), "goal_m": rounded(state.goal_m),
            "target_m": rounded(accepted.get("target_m")), "committed": accepted.get("committed"),
            "at_stop": bool(accepted.get("at_stop")),
            "reach": accepted.get("reach"), "predictions": counters["predictions"]}


class Arm(Protocol):
    """What the live loop drives: the kinematic planner (``RendezvousPlanner``, the default) or a
    real arm (``imureach.robot.franka.FrankaArm``)."""

    config: PlannerConfig  # its rate_hz paces the loop; its hand-over offset goes into contacts
    counters: dict[str, int]  # reported with the prefix planner_

    def set_target(self, target) -> bool: ...

    def go_home(self) -> bool: ...

    def step(self) -> RobotState: ...


class LiveRobot:
    def __init__(self, planner: Arm, config: LiveConfig, stop: Event | None = None, view=None) -> None:
        self.planner = planner
        # with log_prediction(message) and log_robot(record) (imureach.viz.rerun_view.RerunView), or None
        self.view = view
        self.config = config
        self.stop = stop or Event()
        self.counters: Counter[str] = Counter()
        # what the log reports
        self.accepted: dict = {"target_m": None, "reach": None, "committed": None, "at_stop": False}
        self.policy = CommitPolicy(config.commit)
        self._held_cycles = 0  # cycles at the rendezvous point, still
        self._last_reach: int | None = None  # the newest prediction's reach number and time in it, s
        self._last_reach_s: float | None = None
        self._contacted = False  # this reach's contact was published
        self.listener = Listener(config.sub)
        self._log = self._pub = None
        try:
            self._log = open(config.log, "a", buffering=1) if config.log else None
            if config.pub:
                self._pub = Publisher(config.pub, what="the robot's state", option="--pub")
        except BaseException:  # a log that cannot be opened, an address in use: leave nothing open
            self.close()
            raise

    def run(self) -> Counter:
        period = 1.0 / self.planner.config.rate_hz
        started = time.perf_counter()
        cycle = 0
        while not self.stop.is_set():
            if self.config.duration_s is not None and cycle * period >= self.config.duration_s:
                break
            self.cycle()
            cycle += 1
            delay = started + cycle * period - time.perf_counter()
            if delay > 0:
                self.stop.wait(delay)
            else:
                self.counters["late_cycles"] += 1
        self.counters["cycles"] = cycle
        self.counters.update({f"planner_{k}": v for k, v in self.planner.counters.items()})
        return self.counters

    def cycle(self) -> None:
        """One control cycle, without waiting: take the messages, step, log."""
        self._take_messages()
        state = self.planner.step()
        self._emit(state_record(state, self.accepted, self.counters))
        self._maybe_contact(state)

    def _maybe_contact(self, state: RobotState) -> None:
        """After ``contact_after_s`` at the rendezvous point, still, with a target taken: one contact."""
        after = self.config.contact_after_s
        if after is None or self._pub is None or self._contacted or state.goal_m is None:
            return
        there = (self.accepted["target_m"] is not None and np.linalg.norm(state.tcp_m - state.goal_m) <=
                 self.config.arrived_m and np.abs(state.dq).max() < 0.01)
        self._held_cycles = self._held_cycles + 1 if there else 0
        if self._held_cycles / self.planner.config.rate_hz >= after:
            offset = self.planner.config.handover_offset_m * TOWARDS_ROBOT
            message = contact_message(state.tcp_m, offset, self.accepted.get("reach"))
            self.counters["contacts"] += 1
            if not self._pub.send(CONTACT_TOPIC, message):
                self.counters["pub_dropped"] += 1
            self._contacted = True

    def _take_messages(self) -> None:
        """Drain the socket; retarget on the newest prediction that gives somewhere to drive (a
        malformed one, counted, does not hide a good one earlier in the batch). What the log
        reports as taken changes only when the planner accepts it."""
        aim = None  # (goal, committed cell, at the stopped hand) of the newest usable prediction
        skipped = self.listener.undecodable
        for message in self.listener.messages(timeout_s=0):
            topic = message.get("topic")
            if topic is not None:  # counters, or the stream's status while it has no samples
                self.counters["stream_status"] += topic == "status"
                continue
            self.counters["predictions"] += 1
            if self.view is not None:
                self.view.log_prediction(message)
            self.accepted["reach"] = message.get("reach")  # an int or None: checked by the listener
            if self._new_reach(message):
                aim = None
                self._start_reach()
            raw = message.get("target_m")
            position = _sane_point(raw)
            if position is None and raw is not None:
                self.counters["targets_ignored"] += 1
            aim = self._aim(position, message) or aim
        # undecodable, or a prediction whose fields have the wrong types: skipped by the listener
        self.counters["malformed"] += self.listener.undecodable - skipped
        if aim is None:
            return
        target, committed, at_stop = aim
        if self.planner.set_target(target):
            self.accepted.update(target_m=target, committed=committed, at_stop=at_stop)
        else:
            self.counters["targets_refused"] += 1

    def _new_reach(self, message: dict) -> bool:
        """Whether the message starts a reach: flagged ``onset``, or, where that message was lost or
        the stream marks no onsets (``--onset none``, a reset per episode), a new reach number or a
        reach time that went back (counted in ``unflagged_reaches``)."""
        reach, reach_s = message.get("reach"), real(message.get("reach_s"))
        last_reach, last_s = self._last_reach, self._last_reach_s
        self._last_reach = reach if reach is not None else last_reach
        self._last_reach_s = reach_s if reach_s is not None else last_s
        if "onset" in (message.get("flags") or ()):
            self.counters["onsets"] += 1
            return True
        changed = reach is not None and last_reach is not None and reach != last_reach
        went_back = reach_s is not None and last_s is not None and reach_s < last_s
        if changed or went_back:
            self.counters["unflagged_reaches"] += 1
        return changed or went_back

    def _start_reach(self) -> None:
        """A new reach: nothing taken or committed, the robot home to wait for its prediction."""
        self.accepted["target_m"] = self.accepted["committed"] = None
        self.accepted["at_stop"] = False
        self._held_cycles, self._contacted = 0, False
        self.policy.reset()
        self.planner.go_home()

    def _aim(self, position: np.ndarray | None, message: dict) -> tuple[np.ndarray, str | None, bool] | None:
        """Where to drive for a prediction, with the cell committed to and whether it is the stopped
        hand: the commit policy's goal, from its usable ``target_m`` (``position``; None: none), its
        distribution where readable and, once the message says the motion is over (flag
        ``stopped``), its sane ``wrist_m``; a goal that is not sane falls back to the target.
        None: nowhere yet."""
        distribution = None if position is None else from_message(message)
        if distribution is None and position is not None and message.get("target_distribution") is not None:
            self.counters["distributions_ignored"] += 1
        stopped = "stopped" in (message.get("flags") or ())
        wrist = _sane_point(message.get("wrist_m")) if stopped else None
        goal = self.policy.goal(position, distribution, wrist, stopped, message.get("stops"))
        goal = None if goal is None else sane_position(goal)
        if goal is None:
            return None if position is None else (position, None, False)
        return goal, self.policy.committed, self.policy.at_stop

    def _emit(self, record: dict) -> None:
        if self.view is not None:
            self.view.log_robot(record)
        if self._log is not None:
            self._log.write(json.dumps(record, separators=(",", ":")) + "\n")
        if self._pub is not None and not self._pub.send(STATE_TOPIC, record):
            self.counters["pub_dropped"] += 1

    def close(self) -> None:
        self.listener.close()
        if self._log is not None:
            self._log.close()
        if self._pub is not None:
            self._pub.close()


def _sane_point(value) -> np.ndarray | None:
    """Three finite numbers (whatever the size of what came) inside the robot's workspace, else None."""
    xyz = point(value)
    return None if xyz is None else sane_position(xyz)
