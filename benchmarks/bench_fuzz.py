"""Reliability fuzz: the listener and the live robot (its log on) against many hostile messages
over loopback ZeroMQ, bounded in count and in time.

The messages: the fixed corpus of worst cases (deep nesting, megabytes, bytes and msgpack
extension values, non-object tops, NaN and infinities, wrong frames, wrong types in every field
read) and seeded random ones (random and almost-right JSON and msgpack, damaged payloads, raw
bytes), from tests/stream/hostile.py. Every message must be accounted for: used, or skipped and
counted. A crash is an exception out of the listener or the robot; a hang is one message (for
the listener) or one control cycle (for the robot) taking more than a second, or a run that does
not end in time.

    python benchmarks/bench_fuzz.py [--count 20000] [--seconds 120] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import random
import socket
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(1, str(HERE.parent))  # tests.stream.hostile: the messages the fuzz tests send too

from _report import write_section  # noqa: E402

from imureach.robot.live import LiveConfig, LiveRobot  # noqa: E402
from imureach.robot.panda import Panda  # noqa: E402
from imureach.robot.planner import RendezvousPlanner  # noqa: E402
from imureach.stream.listen import Listener, json_line  # noqa: E402
from imureach.stream.wire import PREDICTION_TOPIC, STATUS_TOPIC  # noqa: E402
from tests.stream.hostile import GOOD, corpus, random_message  # noqa: E402

HANG_S = 1.0
PACE_PER_S = 3000  # messages sent per second: the robot drains them at 60 Hz


def free_address() -> str:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{probe.getsockname()[1]}"


def messages(count: int, seed: int) -> list[tuple[str, list[bytes]]]:
    rng = random.Random(seed)
    return corpus() + [random_message(rng) for _ in range(count)]


def subscribed(parts: list[bytes]) -> bool:
    return parts[0].startswith((PREDICTION_TOPIC, STATUS_TOPIC))  # neither subscribes to counters


class Publisher:
    """A PUB socket that sends the messages, paced and bounded in time, then one end marker."""

    END = {**GOOD, "seq": 987_654_321}

    def __init__(self, address: str, cases: list[list[bytes]], deadline: float) -> None:
        import zmq

        self.socket = zmq.Context.instance().socket(zmq.PUB)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.setsockopt(zmq.SNDHWM, 0)  # nothing dropped: every message must be accounted for
        self.socket.bind(address)
        self.cases, self.deadline, self.sent, self.expected = cases, deadline, 0, 0
        self.finished = threading.Event()
        self.thread = threading.Thread(target=self._run)

    def _run(self) -> None:
        time.sleep(0.5)  # the subscription reaches the publisher
        started = time.perf_counter()
        for parts in self.cases:
            if time.perf_counter() > self.deadline:
                break
            self.socket.send_multipart(parts)
            self.sent += 1
            ahead = started + self.sent / PACE_PER_S - time.perf_counter()
            if ahead > 0:
                time.sleep(ahead)
        self.expected = sum(subscribed(p) for p in self.cases[:self.sent])
        self.socket.send_multipart([PREDICTION_TOPIC, json.dumps(self.END).encode()])
        self.finished.set()

    def close(self) -> None:
        self.thread.join()
        self.socket.close()


def fuzz_listener(cases: list[list[bytes]], seconds: float) -> dict:
    address = free_address()
    listener = Listener(address)
    publisher = Publisher(address, cases, time.perf_counter() + seconds)
    received = crashes = hangs = 0
    publisher.thread.start()
    try:
        stream = listener.messages(timeout_s=10.0)
        while True:
            began = time.perf_counter()
            try:
                message = next(stream, None)
                if message is None:
                    hangs += 1  # nothing for 10 s before the end marker
                    break
                if message == Publisher.END:
                    break
                listener.describe(message)
                json_line(message)
            except Exception as error:  # noqa: BLE001 - what the benchmark counts
                crashes += 1
                print(f"listener crash: {error!r}", file=sys.stderr)
                stream = listener.messages(timeout_s=10.0)
                continue
            received += 1
            hangs += time.perf_counter() - began > HANG_S
    finally:
        publisher.close()
        listener.close()
    sent = publisher.expected
    return {"published": publisher.sent, "sent": sent, "used": received, "skipped_counted": listener.undecodable,
            "targets_ignored": listener.targets_ignored, "unaccounted": sent - received - listener.undecodable,
            "crashes": crashes, "hangs": hangs}


def fuzz_robot(cases: list[list[bytes]], seconds: float, log: Path) -> dict:
    address = free_address()
    robot = LiveRobot(RendezvousPlanner(Panda()), LiveConfig(sub=address, log=log))
    publisher = Publisher(address, cases, time.perf_counter() + seconds)
    cycle, durations, counters = robot.cycle, [], robot.counters

    def counted() -> int:
        return counters["malformed"] + counters["predictions"] + counters["stream_status"]

    def timed_cycle() -> None:
        began = time.perf_counter()
        cycle()
        durations.append(time.perf_counter() - began)
        if publisher.finished.is_set() and counted() >= publisher.expected + 1:
            robot.stop.set()  # everything sent has arrived, and the end marker

    robot.cycle = timed_cycle
    crashes = 0
    limit_s = seconds + 30
    timer = threading.Timer(limit_s, robot.stop.set)  # a run that does not end is a hang
    timer.start()
    publisher.thread.start()
    began = time.perf_counter()
    try:
        robot.run()
    except Exception as error:  # noqa: BLE001 - what the benchmark counts
        crashes = 1
        print(f"robot crash: {error!r}", file=sys.stderr)
    finally:
        timer.cancel()
        publisher.close()
        robot.close()
    ran_s = time.perf_counter() - began
    lines = log.read_text().splitlines()
    return {"published": publisher.sent, "sent": publisher.expected, "malformed": counters["malformed"],
            "predictions": counters["predictions"] - 1,
            "stream_status": counters["stream_status"], "targets_ignored": counters["targets_ignored"],
            "unaccounted": publisher.expected + 1 - counted(), "crashes": crashes,
            "hangs": sum(d > HANG_S for d in durations) + (ran_s >= limit_s), "cycles": len(durations),
            "max_cycle_ms": round(1000 * max(durations), 1), "log_lines": len(lines),
            "max_log_line_bytes": max(map(len, lines)), "log_bytes": log.stat().st_size}


def table(kinds: Counter, listener: dict, robot: dict) -> list[str]:
    lines = ["| messages by kind | tried |", "|---|---|"]
    lines += [f"| {kind} | {n} |" for kind, n in sorted(kinds.items())]
    lines += [f"| **all** | **{sum(kinds.values())}** (of which on the counters topic, which neither subscribes to: "
              f"{sum(kinds.values()) - listener['sent']}) |", "",
              "| | sent (subscribed topics) | used | skipped, counted | unaccounted | crashes | hangs |",
              "|---|---|---|---|---|---|---|",
              f"| listener | {listener['sent']} | {listener['used']} | {listener['skipped_counted']} | "
              f"{listener['unaccounted']} | {listener['crashes']} | {listener['hangs']} |",
              f"| live robot (--log) | {robot['sent']} | {robot['predictions'] + robot['stream_status']} | "
              f"{robot['malformed']} | {robot['unaccounted']} | {robot['crashes']} | {robot['hangs']} |"]
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=20000, help="random messages, beside the fixed corpus")
    parser.add_argument("--seconds", type=float, default=120.0, help="time bound for each of the two runs")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    labelled = messages(args.count, args.seed)
    cases = [parts for _, parts in labelled]
    print(f"{len(cases)} messages; the listener ...", flush=True)
    listener = fuzz_listener(cases, args.seconds)
    print(f"  {listener}\nthe live robot ...", flush=True)
    with tempfile.TemporaryDirectory() as scratch:
        robot = fuzz_robot(cases, args.seconds, Path(scratch) / "robot.jsonl")
    print(f"  {robot}", flush=True)
    tried = max(listener["published"], robot["published"])  # the same first messages to both
    kinds = Counter(kind for kind, _ in labelled[:tried])
    command = "python benchmarks/bench_fuzz.py" + ("" if args.count == 20000 else f" --count {args.count}")
    body = "\n".join([
        f"Hostile messages over loopback ZeroMQ: the fixed corpus of tests/stream/hostile.py and {args.count} seeded "
        f"random ones (seed {args.seed}), sent at {PACE_PER_S}/s to `Listener` (with `describe` and the `--json` "
        "rendering) and to `LiveRobot` at 60 Hz with its log on. A crash is an exception out of either; a hang is a "
        f"message or control cycle over {HANG_S:g} s, or a run that does not end.", "",
        *table(kinds, listener, robot), "",
        f"The robot's log: {robot['log_lines']} lines, the longest {robot['max_log_line_bytes']} bytes; its slowest "
        f"cycle {robot['max_cycle_ms']} ms; {robot['targets_ignored']} targets ignored."])
    results = {"messages_by_kind": dict(sorted(kinds.items())), "messages": sum(kinds.values()),
               "listener": listener, "robot": robot,
               "crashes": listener["crashes"] + robot["crashes"], "hangs": listener["hangs"] + robot["hangs"],
               "unaccounted": listener["unaccounted"] + robot["unaccounted"]}
    write_section("reliability-fuzz", command, body, results)
    print(body)


if __name__ == "__main__":
    main()
