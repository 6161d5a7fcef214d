"""The Franka back end of ``imureach robot --franka HOST``: against a fake franky robot (no server,
in the default suite): the goal box before any command, the stop and recovery on a control
exception, the bound on reconnects; and against franky-sim's simulated FR3, where installed
(``pip install -e '.[franka]'``): reaches streamed as prediction messages into the arm, scored from
the pose the arm reports, beside the kinematic planner on the same reaches; and the whole path as
processes: the simulated band, ``imureach stream`` and two ``imureach robot``s on its stream, the
kinematic planner and the simulated arm, both scored against the band's truth."""

from __future__ import annotations

import fcntl
import importlib.util
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from imureach.errors import InputError
from imureach.robot.franka import ArmError, FrankaArm, FrankaConfig, Franky
from imureach.robot.live import LiveConfig, LiveRobot
from imureach.robot.panda import Panda
from imureach.robot.planner import PlannerConfig, RendezvousPlanner, rendezvous_point
from imureach.sim.band import DeviceConfig
from imureach.sim.config import ProtocolConfig
from imureach.sim.reaches import study_reaches
from imureach.stream.wire import PREDICTION_TOPIC

RATE = 60.0


class FakeControlError(Exception):
    """Stands in for franky's ControlException."""


class FakeRobot:
    """franky.Robot as the back end uses it: the hand goes where it is sent, offset by ``lag_m``
    (board x) so that what the arm reports can be told from what was sent."""

    def __init__(self, pose: np.ndarray, lag_m: float = 0.0) -> None:
        self.pose = np.array(pose)
        self.lag_m = lag_m
        self.moves: list[np.ndarray] = []
        self.failing_polls = 0
        self.recover_results: list[bool] = []  # the next recover_from_errors answers, then True
        self.stops = self.recoveries = 0

    @property
    def state(self) -> SimpleNamespace:
        reported = self.pose.copy()
        reported[1, 3] += self.lag_m  # base y is board x
        return SimpleNamespace(q=np.full(7, 0.1), dq=np.zeros(7), ddq_d=np.zeros(7),
                               O_T_EE=SimpleNamespace(matrix=reported))

    def move(self, motion: np.ndarray, asynchronous: bool = False) -> None:
        assert asynchronous
        self.moves.append(motion)
        self.pose = motion

    def poll_motion(self) -> bool:
        if self.failing_polls:
            self.failing_polls -= 1
            raise FakeControlError("libfranka: Move command aborted: motion aborted by reflex! [cartesian_reflex]")
        return True

    def stop(self) -> None:
        self.stops += 1

    def join_motion(self, timeout: float | None = None) -> bool:
        return True

    def recover_from_errors(self) -> bool:
        self.recoveries += 1
        return self.recover_results.pop(0) if self.recover_results else True


class FakeFranky:
    """franky as the back end uses it; ``refuse`` connections after the first ``accept``."""

    errors = (FakeControlError,)

    def __init__(self, robot: FakeRobot, accept: int = 1_000) -> None:
        self.robot, self.accept, self.connects = robot, accept, 0

    def connect(self, host: str, speed_scale: float, realtime: bool) -> FakeRobot:
        self.connects += 1
        if self.connects > self.accept:
            raise FakeControlError(f"libfranka: Connection to FCI refused ({host})")
        return self.robot

    def cartesian_motion(self, pose: np.ndarray) -> np.ndarray:
        return np.array(pose)


@pytest.fixture(scope="module")
def panda() -> Panda:
    return Panda()


def board(panda: Panda, pose: np.ndarray) -> np.ndarray:
    return panda.mount.rotation @ pose[:3, 3] + np.asarray(panda.mount.base_m)


def fake_arm(panda: Panda, lag_m: float = 0.0, accept: int = 1_000, **settings) -> tuple[FrankaArm, FakeRobot,
                                                                                         FakeFranky]:
    robot = FakeRobot(panda.model.fkine(panda.home_q).A, lag_m)
    franky = FakeFranky(robot, accept)
    return FrankaArm(FrankaConfig("fake-arm", retry_wait_s=0.0, **settings), panda, franky), robot, franky


def steps(arm: FrankaArm, seconds: float):
    return [arm.step() for _ in range(int(round(seconds * RATE)))][-1]


def test_a_goal_outside_the_workspace_is_clipped_before_it_is_sent(panda: Panda) -> None:
    arm, robot, _ = fake_arm(panda, lag_m=0.01)
    steps(arm, 0.2)
    assert len(robot.moves) == 1  # home, once
    np.testing.assert_allclose(board(panda, robot.moves[0]), panda.mount.home_tcp_m, atol=1e-3)
    far = np.array([0.9, -0.5, 0.1])  # beyond the goal box in x and y
    assert arm.set_target(far)
    state = steps(arm, 0.2)
    box = arm.config.workspace.goals
    expected = [box.high[0], box.low[1], 0.1]
    np.testing.assert_allclose(rendezvous_point(arm.config, far), expected)
    np.testing.assert_allclose(board(panda, robot.moves[-1]), expected, atol=1e-3)
    assert box.contains(board(panda, robot.moves[-1]), tolerance_m=1e-3)
    # the state is what the arm reports, not what was sent nor the model's
    np.testing.assert_allclose(state.tcp_m, board(panda, robot.moves[-1]) + [0.01, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(state.q, np.full(7, 0.1))
    np.testing.assert_allclose(state.goal_m, expected)
    sent = len(robot.moves)
    for bad in ([np.nan, 0, 0], [5.0, 0, 0], "near", None):  # ignored: nothing more is sent
        assert not arm.set_target(bad)
    steps(arm, 0.2)
    assert len(robot.moves) == sent and arm.counters["ignored"] == 4


def test_a_new_goal_goes_at_most_every_retarget_period_and_the_newest_wins(panda: Panda) -> None:
    arm, robot, _ = fake_arm(panda, retarget_s=0.1)
    steps(arm, 0.2)
    first, newer, newest = [0.1, -0.05, 0.0], [0.12, -0.05, 0.0], [0.15, -0.05, 0.05]
    arm.set_target(first)
    arm.step()
    arm.set_target(newer)
    arm.step()
    arm.set_target(newest)
    assert len(robot.moves) == 2  # home, then the first goal; the others wait for their turn
    steps(arm, 0.1)
    assert len(robot.moves) == 3
    np.testing.assert_allclose(board(panda, robot.moves[-1]), rendezvous_point(arm.config, np.array(newest)),
                               atol=1e-3)


def test_a_control_exception_stops_the_arm_recovers_and_resumes(panda: Panda) -> None:
    arm, robot, franky = fake_arm(panda)
    arm.set_target([0.1, -0.05, 0.1])
    steps(arm, 0.2)
    sent, recoveries = len(robot.moves), robot.recoveries
    robot.failing_polls = 1
    state = arm.step()  # the reflex surfaces here: stopped, recovered on the same connection
    assert robot.stops == 1 and robot.recoveries == recoveries + 1 and franky.connects == 1
    assert arm.counters["control_errors"] == 1 and arm.counters["recoveries"] == 1
    assert "reconnects" not in arm.counters
    np.testing.assert_allclose(state.goal_m, rendezvous_point(arm.config, np.array([0.1, -0.05, 0.1])))
    steps(arm, 0.2)
    assert len(robot.moves) == sent + 1  # the goal went again once the arm was back
    np.testing.assert_allclose(robot.moves[-1], robot.moves[sent - 1])


def test_a_failed_recovery_reconnects(panda: Panda) -> None:
    arm, robot, franky = fake_arm(panda)
    robot.failing_polls = 1
    robot.recover_results = [False]  # the first try fails: reconnect, then recover
    arm.step()
    assert franky.connects == 2 and arm.counters["reconnects"] == 1 and arm.counters["recoveries"] == 1


def test_reconnecting_is_bounded_and_ends_in_one_error(panda: Panda) -> None:
    arm, robot, franky = fake_arm(panda, accept=1, retries=3)
    robot.failing_polls = 1
    robot.recover_results = [False]
    with pytest.raises(ArmError, match=r"fake-arm did not recover .* no tries are left \(3 in a row\); check it"):
        arm.step()
    assert franky.connects == 1 + 2  # the first connection, then a reconnect on each later try
    assert arm.counters["control_errors"] == 1 and "recoveries" not in arm.counters


def test_the_tries_refill_after_a_clean_second_but_not_before(panda: Panda) -> None:
    arm, robot, _ = fake_arm(panda, retries=1, clean_s=1.0)
    robot.failing_polls = 1
    arm.step()
    steps(arm, 1.1)
    robot.failing_polls = 1
    arm.step()  # a clean second passed: recovered again
    assert arm.counters["recoveries"] == 2
    robot.failing_polls = 1
    with pytest.raises(ArmError, match=r"no tries are left \(1 in a row\)"):
        steps(arm, 0.5)


def test_an_arm_that_refuses_or_stands_outside_the_safe_box_is_not_used(panda: Panda) -> None:
    with pytest.raises(ArmError, match="cannot use the Franka arm at fake-arm: .*refused.*FCI is on in Desk"):
        fake_arm(panda, accept=0)
    outside = panda.model.fkine(panda.home_q).A
    outside[2, 3] += 1.0  # a metre above home
    with pytest.raises(ArmError, match=r"outside the safe box: guide it into the shared workspace"):
        FrankaArm(FrankaConfig("fake-arm"), panda, FakeFranky(FakeRobot(outside)))


def test_a_hand_reported_outside_the_safe_box_stops_the_arm(panda: Panda) -> None:
    arm, robot, _ = fake_arm(panda, lag_m=0.0)
    steps(arm, 0.2)
    robot.lag_m = 1.0  # the arm reports its hand a metre to the side
    arm.step()
    assert arm.counters["outside_safe"] == 1 and robot.stops == 1


def test_imureach_robot_franka_drives_the_arm_logs_what_it_reports_and_stops_it_at_exit(
        panda: Panda, tmp_path: Path, monkeypatch, capsys) -> None:
    from imureach.cli import main
    from imureach.robot import franka

    robot = FakeRobot(panda.model.fkine(panda.home_q).A, lag_m=0.002)
    monkeypatch.setattr(franka, "Franky", lambda: FakeFranky(robot))
    log = tmp_path / "robot.jsonl"
    assert main(["robot", "--franka", "fake-arm", "--sub", f"tcp://127.0.0.1:{_free_port()}", "--duration", "0.3",
                 "--log", str(log)]) == 0
    states = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(states) == 18 and len(robot.moves) == 1  # home, once
    np.testing.assert_allclose(states[-1]["tcp_m"], np.add(panda.mount.home_tcp_m, [0.002, 0, 0]), atol=1e-5)
    assert robot.stops == 1  # at exit
    assert "Franka arm at fake-arm" in capsys.readouterr().err


def test_without_franky_the_command_names_the_install(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "franky", None)
    with pytest.raises(InputError, match=r"--franka needs franky-control: pip install -e '\.\[franka\]'"):
        Franky()
    with pytest.raises(InputError, match="--franka needs the arm's address"):
        FrankaConfig(" ")


# -- against franky-sim: a simulated FR3 (MuJoCo) speaking the libfranka protocol on 127.0.0.1 -----------------

def _importable(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):  # ValueError: a module blocked in sys.modules
        return False


SIMULATED = _importable("franky") and _importable("franky_sim")
SIM_HOST = "127.0.0.1"
SUCCESS_M = 0.06  # the paper's criterion: the robot's hand within 60 mm of the true wrist
WINDOW = 60  # frames (1 s) after the motion's end in which a reach may succeed
FIRST_PREDICTION = 30  # frames into the reach before the first target prediction
START_ERROR_M = 0.08  # the stand-in prediction's error at its first frame, shrinking to none at the motion's end


@pytest.fixture
def franky_sim(tmp_path_factory: pytest.TempPathFactory):
    """franky-sim's server with one FR3 on 127.0.0.1, stopped at the end. One at a time across the
    suite's workers: the server listens on libfranka's fixed ports, so a second one would not start."""
    with open(tmp_path_factory.getbasetemp().parent / "franky_sim.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, after the server has stopped
        yield from _franky_sim_server()


def _franky_sim_server():
    server = subprocess.Popen([sys.executable, "-m", "franky_sim.run_server", "--simulator", "mujoco",
                               "--hostname", SIM_HOST], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              env={**os.environ, "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1"})
    try:
        printed = []
        for line in server.stdout:
            printed.append(line)
            if "Connect to the server" in line:
                break
        assert server.poll() is None, "franky-sim did not start:\n" + "".join(printed)
        yield SIM_HOST
    finally:
        server.send_signal(signal.SIGINT)  # its own clean shutdown
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def prediction_stream(reaches, rng: np.random.Generator) -> list[tuple[int, int, dict]]:
    """(reach, frame, message) per 60 Hz frame: an onset, no target for FIRST_PREDICTION frames, then
    a target that closes in on the true final wrist from START_ERROR_M away (a stand-in for the
    model: this test is about the arm), held for the window after the motion ends."""
    frames = []
    for e in range(len(reaches)):
        end = int(np.ceil(reaches.motion_end_s[e] * RATE))
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        for t in range(end + WINDOW):
            left = np.clip((end - t) / (end - FIRST_PREDICTION), 0.0, 1.0)
            target = reaches.wrist[e, -1] + START_ERROR_M * left * direction
            frames.append((e, t, {"reach": e, "flags": ["onset"] if t == 0 else [],
                                  "target_m": None if t < FIRST_PREDICTION else target.round(6).tolist()}))
    return frames


def scores(reaches, frames, tcp_m: np.ndarray) -> list[bool]:
    """Per reach: the hand (N, 3) m within SUCCESS_M of the true wrist at some frame of the window."""
    met = [False] * len(reaches)
    for (e, t, _), hand in zip(frames, tcp_m):
        end = int(np.ceil(reaches.motion_end_s[e] * RATE))
        wrist = reaches.wrist[e, min(t, reaches.wrist.shape[1] - 1)]
        if t >= end and np.linalg.norm(hand - wrist) <= SUCCESS_M:
            met[e] = True
    return met


def kinematic_run(panda: Panda, frames) -> np.ndarray:
    """(N, 3) m: the kinematic planner's hand on the same messages, one per cycle, as the live loop takes them."""
    planner = RendezvousPlanner(panda)
    hands = []
    for _, _, message in frames:
        if "onset" in message["flags"]:
            planner.go_home()
        if message["target_m"] is not None:
            planner.set_target(message["target_m"])
        hands.append(planner.step().tcp_m)
    return np.array(hands)


def publish_and_cycle(robot: LiveRobot, publisher, messages: list[dict]) -> None:
    """Each message published, then one control cycle a 60th of a second later, which takes it."""
    started = time.perf_counter()
    for k, message in enumerate(messages):
        publisher.send_multipart([PREDICTION_TOPIC, json.dumps(message).encode()])
        time.sleep(max(0.0, started + (k + 1) / RATE - time.perf_counter()))
        robot.cycle()


needs_franky_sim = pytest.mark.skipif(not SIMULATED, reason="franky-sim / franky-control not installed (pip install -e "
                                                            "'.[franka]'): the simulated Franka arm's test is skipped")


@needs_franky_sim
def test_reaches_streamed_into_the_simulated_arm_meet_the_hand(franky_sim: str, panda: Panda, tmp_path: Path) -> None:
    import zmq

    reaches = study_reaches("p1", 2, seed=2000)  # two: the arm goes home and out again between them
    frames = prediction_stream(reaches, np.random.default_rng(0))
    address, log = f"tcp://127.0.0.1:{_free_port()}", tmp_path / "robot.jsonl"
    publisher = zmq.Context.instance().socket(zmq.PUB)
    publisher.setsockopt(zmq.LINGER, 0)
    publisher.bind(address)
    arm = FrankaArm(FrankaConfig(franky_sim, realtime=False), panda)
    robot = LiveRobot(arm, LiveConfig(sub=address, log=log))
    try:
        home = np.asarray(panda.mount.home_tcp_m)
        deadline = time.monotonic() + 15
        while np.linalg.norm(arm.step().tcp_m - home) > 0.005:  # from franky-sim's start pose; subscribed meanwhile
            assert time.monotonic() < deadline, "the arm never reached home"
            time.sleep(1 / RATE)
        publish_and_cycle(robot, publisher, [message for _, _, message in frames])
        publish_and_cycle(robot, publisher, [frames[-1][2]] * int(RATE))  # a second more on the last goal
    finally:
        robot.close()
        arm.close()
        publisher.close()
    states = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(states) == len(frames) + int(RATE) and robot.counters["predictions"] == len(states)
    reported = np.array([s["tcp_m"] for s in states])  # the arm's own cartesian state (franky's O_T_EE)
    # franky-sim 1.0.4 reports the commanded pose there (its O_T_EE aliases O_T_EE_d); its measured
    # joints lag behind it in motion, so the hand they put, on the Panda's (= FR3's) kinematics, is scored too
    measured = np.array([panda.tcp(np.array(s["q"])) for s in states])
    played = len(frames)
    figures = {name: sum(scores(reaches, frames, hands[:played])) for name, hands in
               (("arm, reported pose", reported), ("arm, reported joints", measured),
                ("kinematic planner", kinematic_run(panda, frames)))}
    print(f"reaches within {SUCCESS_M * 1000:.0f} mm of the wrist, of {len(reaches)}: {figures}; "
          f"arm counters {dict(arm.counters)}")
    assert figures["kinematic planner"] == len(reaches)  # the stream is good enough: the figure to compare with
    # the arm went where the predictions sent it: each reach's goal far closer at its window's end than at
    # the reach's first prediction, and the last goal reached once held for a second
    for e in range(len(reaches)):
        last = max(k for k, (reach, _, _) in enumerate(frames) if reach == e)
        first = min(k for k, (reach, t, _) in enumerate(frames) if reach == e and t == FIRST_PREDICTION)
        goal = np.array(states[last]["goal_m"])
        np.testing.assert_allclose(goal, rendezvous_point(arm.config, np.array(frames[last][2]["target_m"])))
        assert np.linalg.norm(measured[last] - goal) < 0.3 * np.linalg.norm(measured[first] - goal), f"reach {e}"
    np.testing.assert_allclose(measured[-1], states[-1]["goal_m"], atol=0.005)
    np.testing.assert_allclose(reported[-1], measured[-1], atol=0.002)  # at rest the two agree
    assert arm.counters["recoveries"] == arm.counters["control_errors"] and arm.counters["outside_safe"] == 0



# -- the whole path: the simulated band -> `imureach stream` -> two `imureach robot`s, one on the simulated arm ----

BAND_REACHES, BAND_REST_S = 1, 0.6
TAKEN_TOLERANCE_M = 0.01  # a target one robot skipped (two in one cycle) lies near the path between its neighbours
SCORE_TOLERANCE_M = 0.005  # at a window's end both hands have held the same goal for over a second


def _states(log: Path) -> list[dict]:
    return [json.loads(line) for line in log.read_text().splitlines()]


def _last_state(log: Path) -> dict | None:
    """The newest whole line of a robot's log (it may be writing the next one), or None."""
    text = log.read_text() if log.exists() else ""
    lines = text[:text.rfind("\n") + 1].splitlines()
    return json.loads(lines[-1]) if lines else None


def _wait_until_near(robot: subprocess.Popen, log: Path, panda: Panda, goal_m, what: str, tolerance_m: float,
                     timeout_s: float = 30.0) -> None:
    """Until the arm's robot logs its hand, reported and from its joints, within ``tolerance_m`` of
    ``goal_m`` (3,) m (None: the goal in that same line)."""
    deadline = time.monotonic() + timeout_s
    while True:
        state = _last_state(log)
        if state is not None and (goal_m is not None or state["goal_m"] is not None):
            goal = np.asarray(state["goal_m"] if goal_m is None else goal_m)
            if max(np.linalg.norm(np.array(state["tcp_m"]) - goal),
                   np.linalg.norm(panda.tcp(np.array(state["q"])) - goal)) < tolerance_m:
                return
        assert robot.poll() is None, robot.stderr.read()
        assert time.monotonic() < deadline, f"the arm never reached {what}: {state}"
        time.sleep(0.05)


def _wait_until_home(robot: subprocess.Popen, log: Path, panda: Panda) -> None:
    """Until the arm's robot logs its hand, reported and from its joints, within 5 mm of home."""
    _wait_until_near(robot, log, panda, panda.mount.home_tcp_m, "home", 0.005)


def _wait_until_held(robot: subprocess.Popen, log: Path, panda: Panda) -> None:
    """Until the arm's robot logs its hand, reported and from its joints, well within 5 mm of its
    goal: the hold the test checks once the robots have stopped."""
    _wait_until_near(robot, log, panda, None, "its last goal", 0.0025)


def run_band_to_arm(host: str, model: Path, panda: Panda, folder: Path) -> tuple[list[dict], dict[str, list[dict]]]:
    """The band, the stream and two robots on it, the kinematic planner and the arm at ``host``, as
    processes on loopback; the band's truth and each robot's log."""
    from tests.robot.test_live import _imureach, _stop, _wait_for_line

    address, link, truth = f"tcp://127.0.0.1:{_free_port()}", folder / "device", folder / "truth.jsonl"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    logs = {"kinematic planner": folder / "kinematic.jsonl", "simulated arm": folder / "arm.jsonl"}
    running: list[subprocess.Popen] = []

    def start(*args: str) -> subprocess.Popen:
        running.append(_imureach(*args, env=env))
        return running[-1]

    try:
        robots = [start("robot", "--sub", address, "--log", str(logs["kinematic planner"])),
                  start("robot", "--sub", address, "--franka", host, "--no-realtime", "--log",
                        str(logs["simulated arm"]))]
        for robot in robots:
            _wait_for_line(robot, "robot planner on")  # subscribed before anything is published
        # the stream loads its model while the arm drives home, and waits for the band's port
        stream = start("stream", "--source", f"serial:{link}", "--model", str(model), "--sink", f"zmq:{address}")
        _wait_until_home(robots[1], logs["simulated arm"], panda)  # from franky-sim's start pose
        # the band, plugged in once the arm is home, plays from when the stream opens its port
        device = start("device", "simulate", "--link", str(link), "--reaches", str(BAND_REACHES), "--rest",
                       str(BAND_REST_S), "--truth", str(truth))
        device.wait(timeout=60)
        _wait_until_held(robots[1], logs["simulated arm"], panda)  # both robots hold the last goal
        stream.send_signal(signal.SIGINT)
        for robot in robots:  # at once: the band has ended, nothing more comes
            robot.send_signal(signal.SIGTERM)
        for process in (stream, *robots):
            process.wait(timeout=30)
    finally:  # whatever timed out, no process is left running
        for process in reversed(running):
            _stop(process)
    for robot in robots:
        assert robot.returncode == 0, robot.stderr.read()
    return _states(truth), {name: _states(log) for name, log in logs.items()}


def onset_times(states: list[dict], reaches: int) -> list[float]:
    """(reaches,) s, the robot's clock: its first cycle on each reach, when the stream's onset reached it."""
    assert {s["reach"] for s in states} <= {None, -1, *range(reaches)}, "the stream found other reaches than the band's"
    times = []
    for e in range(reaches):
        lines = [s for s in states if s["reach"] == e]
        assert lines, f"reach {e} never reached the robot"
        times.append(lines[0]["time_s"])
    return times


def windows(truth: list[dict], onsets_s: list[float]) -> list[tuple[float, float]]:
    """(start, end) s per reach on the robot's clock (its cycles, not the band's): from the motion's end
    to the next reach's onset (the last reach: to the band's end), each set off from the onset the
    robot logs by the band's frame counts. The truth file has no motion end: the episode's end (the
    wrist at its final position from there on, held) stands for it, so a window starts no earlier
    than the true one. The onsets the robot logs come a few frames after the band's (the detector
    confirms a motion once it has begun), so every window sits that much later, for both robots alike."""
    period, episode = 1.0 / RATE, ProtocolConfig().episode_length
    spans = []
    for e, reach in enumerate(truth):
        played = round((reach["end_unix_s"] - reach["start_unix_s"]) / period)  # the episode, hold (and last rest)
        last = e + 1 == len(truth)
        assert played == episode + round(DeviceConfig().hold_s * RATE) + last * round(BAND_REST_S * RATE)
        start = onsets_s[e] + (reach["first_seq"] + episode - reach["onset_seq"]) * period
        end = onsets_s[e] + (reach["first_seq"] + played - reach["onset_seq"]) * period if last else onsets_s[e + 1]
        spans.append((start, end))
    return spans


def window_hands(states: list[dict], hands_m: np.ndarray, truth: list[dict]) -> list[np.ndarray]:
    """Per reach: the hand's positions (n, 3) m, from the (N, 3) a log holds, in the reach's window."""
    times = np.array([s["time_s"] for s in states])
    spans = windows(truth, onset_times(states, len(truth)))
    inside = [(times >= start - 1e-9) & (times < end - 1e-9) for start, end in spans]
    for reach, cycles in zip(truth, inside):
        assert cycles.sum() > 30, f"reach {reach['reach']}: {cycles.sum()} cycles in its window"
    return [hands_m[cycles] for cycles in inside]


def reach_distances(hands: list[np.ndarray], truth: list[dict]) -> list[tuple[float, float]]:
    """Per reach: the (closest, last) distance, m, from its window's hands to the true final wrist."""
    distances = [np.linalg.norm(window - reach["final_wrist_m"], axis=1) for window, reach in zip(hands, truth)]
    return [(float(d.min()), float(d[-1])) for d in distances]


def taken(states: list[dict], e: int) -> list[tuple[float, ...]]:
    """The targets the robot took during reach ``e``, in order, each once."""
    targets: list[tuple[float, ...]] = []
    for s in states:
        if s["reach"] == e and s["target_m"] is not None and (not targets or tuple(s["target_m"]) != targets[-1]):
            targets.append(tuple(s["target_m"]))
    return targets


def _off_path_m(points_m: np.ndarray, path_m: np.ndarray) -> np.ndarray:
    """(N,) m: each of the (N, 3) points' distance to the polyline through the (M, 3) path's points."""
    start, end = path_m[:-1], path_m[1:]
    if len(path_m) == 1:
        start = end = path_m
    along = end - start
    share = np.einsum("nmk,mk->nm", points_m[:, None] - start[None], along) / np.maximum(
        np.einsum("mk,mk->m", along, along), 1e-18)
    nearest = start[None] + np.clip(share, 0.0, 1.0)[..., None] * along[None]
    return np.linalg.norm(points_m[:, None] - nearest, axis=-1).min(axis=1)


def assert_same_targets(first: list[tuple[float, ...]], second: list[tuple[float, ...]]) -> None:
    """Two robots on one stream took the same targets. A cycle that finds several messages keeps the
    newest, so each took a subsequence of the stream's: those both took come in the same order, each
    reach ends on the same target, and each target one took lies within TAKEN_TOLERANCE_M of the
    path through those the other took."""
    both = set(first) & set(second)
    assert [t for t in first if t in both] == [t for t in second if t in both]
    assert first[-1] == second[-1]
    for mine, theirs in ((first, second), (second, first)):
        off = _off_path_m(np.array(mine), np.array(theirs))
        assert off.max() <= TAKEN_TOLERANCE_M, f"a target {off.max() * 1000:.1f} mm off the other robot's"


def _figure(distances: list[tuple[float, float]]) -> str:
    met = sum(closest <= SUCCESS_M for closest, _ in distances)
    return f"{met} of {len(distances)} met, closest/last (mm) " + ", ".join(
        f"{closest * 1000:.0f}/{last * 1000:.0f}" for closest, last in distances)


@needs_franky_sim
@pytest.mark.slow
def test_the_band_streamed_into_the_simulated_arm_scores_as_the_kinematic_planner(
        franky_sim: str, saved_target_dir: Path, panda: Panda, tmp_path: Path) -> None:
    truth, logs = run_band_to_arm(franky_sim, saved_target_dir, panda, tmp_path)
    kinematic, arm = logs["kinematic planner"], logs["simulated arm"]
    assert len(truth) == BAND_REACHES
    for e in range(BAND_REACHES):
        assert_same_targets(taken(kinematic, e), taken(arm, e))
    reported = np.array([s["tcp_m"] for s in arm])
    measured = np.array([panda.tcp(np.array(s["q"])) for s in arm])  # franky-sim's O_T_EE is the commanded pose
    safe = PlannerConfig().workspace.safe
    assert safe.contains(reported, tolerance_m=1e-3).all() and safe.contains(measured, tolerance_m=1e-3).all()
    for hand in (reported[-1], measured[-1]):  # after holding the last goal
        np.testing.assert_allclose(hand, arm[-1]["goal_m"], atol=0.005)
    hands = {"kinematic planner": window_hands(kinematic, np.array([s["tcp_m"] for s in kinematic]), truth),
             "simulated arm, reported pose": window_hands(arm, reported, truth),
             "simulated arm, reported joints": window_hands(arm, measured, truth)}
    figures = {name: reach_distances(windowed, truth) for name, windowed in hands.items()}
    print(f"\nthe band's {BAND_REACHES} reaches through `imureach stream` (tiny model), the hand within "
          f"{SUCCESS_M * 1000:.0f} mm of the true wrist:")
    for name, distances in figures.items():
        print(f"  {name}: {_figure(distances)}")
    for name in ("simulated arm, reported pose", "simulated arm, reported joints"):
        for e, ((_, mine), (_, planned)) in enumerate(zip(figures[name], figures["kinematic planner"])):
            assert abs(mine - planned) <= SCORE_TOLERANCE_M, (name, e, mine, planned)
            # where the score is taken, the arm's hand is the planner's: the same goal, reached
            np.testing.assert_allclose(hands[name][e][-1], hands["kinematic planner"][e][-1], atol=SCORE_TOLERANCE_M)
