"""The live self-calibration path: the robot publishes one contact per reach once its hand has held
at the rendezvous point, and the stream's learner turns contacts into the saved profile's
correction, skipping and counting what it cannot read."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from imureach.calibration.fit import held_estimate
from imureach.calibration.learn import ContactLearner
from imureach.calibration.profile import Profile, read_profile, write_profile
from imureach.data.dataset import Dataset
from imureach.data.schema import IMU_CHANNELS
from imureach.models.checkpoint import Checkpoint, load_checkpoint
from imureach.robot.live import LiveConfig, LiveRobot
from imureach.robot.panda import Panda
from imureach.robot.planner import TOWARDS_ROBOT, RendezvousPlanner
from imureach.stream.contact import contact_message
from imureach.stream.predictor import PredictorConfig, StreamingPredictor
from imureach.stream.sample import ImuSample
from imureach.stream.wire import CONTACT_TOPIC, Publisher, decode, subscriber
from tests.stream.test_listen_fuzz import free_port


def _receive(socket, timeout_s: float = 2.0) -> list[bytes] | None:
    import zmq

    return socket.recv_multipart() if socket.poll(timeout_s * 1000, zmq.POLLIN) else None


def test_the_robot_publishes_one_contact_per_reach_where_its_hand_put_the_wrist(tmp_path: Path) -> None:
    planner = RendezvousPlanner(Panda())
    pub = f"tcp://127.0.0.1:{free_port()}"
    robot = LiveRobot(planner, LiveConfig(sub=f"tcp://127.0.0.1:{free_port()}", pub=pub, contact_after_s=0.2))
    contacts = subscriber(pub, (CONTACT_TOPIC,))
    time.sleep(0.3)  # the subscription reaches the publisher
    try:
        target = [0.05, -0.05, 0.1]
        message = {"schema": "imureach.prediction/1", "seq": 1, "target_m": target, "reach": 0, "flags": []}
        robot.listener.messages = lambda timeout_s=None: iter([message])
        robot.cycle()
        robot.listener.messages = lambda timeout_s=None: iter(())
        for _ in range(600):  # 10 s of control cycles: the hand gets there and holds
            robot.cycle()
        received = _receive(contacts)
        assert received is not None and robot.counters["contacts"] == 1
        _, contact = decode(received, frozenset({"contact"}))
        hand = np.array(contact["robot_hand_m"])
        assert np.allclose(contact["wrist_m"], hand - planner.config.handover_offset_m * TOWARDS_ROBOT, atol=1e-6)
        assert np.allclose(contact["wrist_m"], target, atol=0.012)  # the goal was the target plus the offset
        assert _receive(contacts, 0.3) is None  # one per reach
    finally:
        contacts.close()
        robot.close()


@pytest.fixture()
def wrist_model(saved_wrist_dir: Path) -> Checkpoint:
    return load_checkpoint(saved_wrist_dir)


def test_the_learner_saves_each_accepted_contact_and_counts_what_it_cannot_read(
        wrist_model: Checkpoint, written_dataset: Dataset, tmp_path: Path) -> None:
    predictor = StreamingPredictor(wrist_model, PredictorConfig(onset="none"))
    values = written_dataset.frames(IMU_CHANNELS)[0, -1].astype(np.float32)
    predictor.step(ImuSample(values=values, received_s=0.0))
    path = write_profile(Profile("p1", wrist_model.model_hash, "wrist", "offset", None), tmp_path / "p1.json")
    address = f"tcp://127.0.0.1:{free_port()}"
    publisher = Publisher(address)
    learner = ContactLearner(address, predictor, wrist_model, read_profile(path), path)
    time.sleep(0.3)
    try:
        estimate = held_estimate(predictor, "offset", values[None], 60.0)
        wrist = estimate + np.array([0.03, -0.02, 0.05])  # the model is 6 cm off for this person
        publisher.send(CONTACT_TOPIC, {"schema": "imureach.contact/1", "wrist_m": [0, "x", 0]})
        publisher.socket.send_multipart([CONTACT_TOPIC, b"{not json"])
        publisher.send(CONTACT_TOPIC, contact_message(wrist + 0.02 * TOWARDS_ROBOT, 0.02 * TOWARDS_ROBOT, 0))
        publisher.send(CONTACT_TOPIC, contact_message(estimate + [2.0, 0, 0], [0, 0, 0], 0))  # 2 m off: not the hand
        deadline = time.monotonic() + 3
        while sum(learner.counters.values()) < 4 and time.monotonic() < deadline:
            learner.poll(predictor.last_values)
            time.sleep(0.02)
        assert dict(learner.counters) == {"contacts_malformed": 2, "contacts_accepted": 1, "contacts_rejected": 1}
        saved = read_profile(path)
        assert saved.contacts == 1 and np.allclose(saved.value_m, [0.03, -0.02, 0.05], atol=1e-5)
        assert np.allclose(predictor.offset_m, [0.03, -0.02, 0.05], atol=1e-5)  # applied from the next sample on
        assert json.loads(path.read_text())["schema"] == "imureach.profile/2"
    finally:
        learner.close()
        publisher.close()


def test_a_contact_is_estimated_over_the_hold_before_it(wrist_model: Checkpoint, written_dataset: Dataset,
                                                        tmp_path: Path) -> None:
    predictor = StreamingPredictor(wrist_model, PredictorConfig(onset="none"))
    path = write_profile(Profile("p1", wrist_model.model_hash, "wrist", "offset", None), tmp_path / "p1.json")
    address = f"tcp://127.0.0.1:{free_port()}"
    publisher = Publisher(address)
    learner = ContactLearner(address, predictor, wrist_model, read_profile(path), path)
    frames = written_dataset.frames(IMU_CHANNELS)[0, -12:].astype(np.float32)
    try:
        for k, values in enumerate(frames):  # the stream polls once a sample (and may poll again)
            predictor.step(ImuSample(values=values, received_s=k / 60.0))
            learner.poll(predictor.last_values)
            learner.poll(predictor.last_values)
        time.sleep(0.3)
        hold = held_estimate(predictor, "offset", frames, 60.0)  # the mean over the last HOLD_S: 9 samples
        assert not np.allclose(hold, held_estimate(predictor, "offset", frames[-1:], 60.0))  # the test can tell
        publisher.send(CONTACT_TOPIC, contact_message(hold + [0.03, 0.0, 0.0] + 0.02 * TOWARDS_ROBOT,
                                                      0.02 * TOWARDS_ROBOT, 0))
        deadline = time.monotonic() + 3
        while not learner.counters and time.monotonic() < deadline:
            learner.poll(predictor.last_values)
            time.sleep(0.02)
        assert dict(learner.counters) == {"contacts_accepted": 1}
        assert np.allclose(read_profile(path).value_m, [0.03, 0.0, 0.0], atol=1e-5)
    finally:
        learner.close()
        publisher.close()


def test_the_learner_asks_at_each_new_reach_whether_the_torso_band_saw_a_move(
        wrist_model: Checkpoint, written_dataset: Dataset, tmp_path: Path) -> None:
    predictor = StreamingPredictor(wrist_model, PredictorConfig(onset="detect"))
    path = write_profile(Profile("p1", wrist_model.model_hash, "wrist", "offset", None), tmp_path / "p1.json")
    address = f"tcp://127.0.0.1:{free_port()}"
    learner = ContactLearner(address, predictor, wrist_model, read_profile(path), path)
    asked = []
    learner.correction.reach_started = lambda rest: asked.append((predictor.reach, rest)) or True
    try:
        for episode in range(2):  # each recorded episode: rest, then a reach the onset detector finds
            for k, values in enumerate(written_dataset.frames(IMU_CHANNELS)[episode].astype(np.float32)):
                predictor.step(ImuSample(values=values, received_s=k / 60.0))
                learner.poll(predictor.last_values)
                learner.poll(predictor.last_values)  # polling again before the next sample asks nothing more
        assert [reach for reach, _ in asked] == list(range(predictor.reach + 1)) and predictor.reach >= 1
        assert all(rest is None for _, rest in asked)  # a two-band model: no torso reading to compare
        assert learner.counters["stance_moves"] == len(asked)
    finally:
        learner.close()


@pytest.mark.slow
def test_band_stream_and_robot_learn_the_profile_from_hand_overs_as_processes(saved_target_dir: Path,
                                                                             tmp_path: Path) -> None:
    """`device simulate` -> `stream --profile --learn-from` -> `robot --pub --contact-after`: every
    hand-over the robot publishes reaches the stream, which counts it and saves what it accepted."""
    import os
    import signal

    from imureach.cli import main
    from tests.robot.test_live import _imureach, _stop, _wait_for_line

    profile, link = tmp_path / "p1.json", tmp_path / "band"
    assert main(["calibrate", "--model", str(saved_target_dir), "--participant", "p1", "--out", str(profile),
                 "--touches", "0"]) == 0
    stream_at, robot_at = f"tcp://127.0.0.1:{free_port()}", f"tcp://127.0.0.1:{free_port()}"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    robot = _imureach("robot", "--sub", stream_at, "--pub", robot_at, "--contact-after", "0.1", env=env)
    _wait_for_line(robot, "robot planner on")
    # 0.5 s rests: the robot meets the hand about 0.9 s after a reach's onset, over 2 s before the reach's last sample
    device = _imureach("device", "simulate", "--link", str(link), "--reaches", "2", "--rest", "0.5", env=env)
    stream = None
    try:
        # the stream loads its model while the band starts (it plays once the stream opens its port)
        stream = _imureach("stream", "--source", f"serial:{link}", "--model", str(saved_target_dir),
                           "--sink", f"zmq:{stream_at}", "--profile", str(profile), "--learn-from", robot_at, env=env)
        device.wait(timeout=120)
        # the band has ended: no sample comes to learn from, and the stream takes contacts as samples come, so the
        # robot may stop now (its exit takes longest) while the stream finishes what it has read
        robot.send_signal(signal.SIGTERM)
        time.sleep(1.0)
        stream.send_signal(signal.SIGINT)
        _, stream_err = stream.communicate(timeout=30)
    finally:
        for process in (stream, device):
            if process is not None:
                _stop(process)
        robot.send_signal(signal.SIGTERM)
        _, robot_err = robot.communicate(timeout=30)
    contacts = int(robot_err.split("contacts ")[1].split(",")[0]) if "contacts " in robot_err else 0
    assert contacts >= 1, robot_err  # the robot met (what it took for) the hand at least once
    ended = stream_err[stream_err.index("stream ended"):]
    heard = sum(int(ended.split(f"{kind} ")[1].split(",")[0]) for kind in ("contacts_accepted", "contacts_rejected")
                if f"{kind} " in ended)
    assert heard == contacts, (robot_err, ended)  # every contact published was taken, accepted or not
    saved = read_profile(profile)
    accepted = int(ended.split("contacts_accepted ")[1].split(",")[0]) if "contacts_accepted " in ended else 0
    assert saved.contacts == accepted and (saved.value_m is not None) == (accepted > 0)
