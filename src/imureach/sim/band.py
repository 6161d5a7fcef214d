"""A simulated wearable on a pseudo-terminal: the whole serial path runs without hardware.

Simulated reaches (``band_reaches``, each preceded by a rest) stream through a pty at the device's rate in either
protocol, from the moment a reader first opens the port (none is played to nobody). The port is
also reachable through a stable link, so a reader can find it again after the device is
unplugged and plugged back (a new pty behind the same link). The truth of every reach (its
target, and when it was sent) goes to a JSON-lines file for listeners and tests. With the torso
band (``torso``, framed protocol only) it sends three-band frames: the same arm readings, and the
sternum band's.
"""

from __future__ import annotations

import json
import os
import select
import time
import tty
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from threading import Event, Lock

import numpy as np

from imureach.errors import InputError
from imureach.sim.mocap import MocapExportConfig, MocapRecorder
from imureach.sim.reaches import BandReach, band_reaches, played_frames
from imureach.stream.protocol import make_encoder
from imureach.stream.protocol.framed import ALL_BLOCKS, TORSO_BLOCKS


@dataclass(frozen=True)
class DeviceConfig:
    protocol: str = "legacy"
    sample_rate_hz: float = 60.0
    rest_s: float = 1.0  # the arm rests this long before each reach
    hold_s: float = 0.5  # and stays at the target this long after it (beyond the episode's 2 s)
    reaches: int | None = None  # stop after this many; None: until stopped
    seed: int = 1000  # reaches differ from the default training campaign (seed 0)...
    device_seed: int = 0  # ...but the band is the one it was recorded with (its sensor errors)
    encoder_options: dict = field(default_factory=dict)
    # bytes kept for a reader that is away or slow, beyond the pty's own buffer; older ones are dropped
    max_backlog_bytes: int = 16384
    plan: tuple[str, ...] | None = None  # reach these cells in this order (a guided session); None: any
    mocap: MocapExportConfig | None = None  # also export what a motion-capture system saw
    # hold the first reach until a reader opens the port: a recorder started after the band
    # would otherwise miss the first reach of a plan and wait for it forever
    wait_for_reader: bool = True
    torso: bool = False  # a third band, on the sternum: three-band frames (framed protocol only)

    def __post_init__(self) -> None:
        if self.torso and self.protocol != "framed":
            raise InputError(f"the torso band needs the framed protocol (the {self.protocol} protocol carries the "
                             "arm's two bands only): use --protocol framed with --torso")

    def build_encoder(self):
        """The device's encoder: a three-band one (all nine blocks) where the torso is worn, unless
        ``encoder_options`` name the blocks."""
        blocks = {"blocks": ALL_BLOCKS | TORSO_BLOCKS} if self.torso else {}
        return make_encoder(self.protocol, **{**blocks, **self.encoder_options})


READER_SETTLE_S = 0.1  # after opening, a reader configures and flushes the port: send after that


class SimulatedDevice:
    def __init__(self, config: DeviceConfig, link: Path | None = None, truth: Path | None = None) -> None:
        self.config = config
        self.link = link
        self.truth_path = truth
        self.encoder = config.build_encoder()
        self.counters: Counter[str] = Counter()
        self.stop = Event()
        self._master: int | None = None
        self._slave: int | None = None
        self.port: str | None = None
        self._backlog = bytearray()
        self._lock = Lock()  # plug/unplug may come from another thread than the one writing
        if config.mocap is not None:
            _check_writable(config.mocap.path)  # now, not when the session is over

    def plug(self) -> str:
        """Open a new pseudo-terminal (and point the link at it); returns the port's path."""
        with self._lock:
            return self._plug()

    def _plug(self) -> str:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # bytes pass untouched: no echo, no newline translation
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        if self.link is not None:
            staging = self.link.with_name(self.link.name + ".new")
            staging.unlink(missing_ok=True)
            staging.symlink_to(self.port)
            os.replace(staging, self.link)
        return self.port

    def unplug(self) -> None:
        """Close the pty, as pulling the USB cable would: a reader's next read fails."""
        with self._lock:
            self._unplug()

    def _unplug(self) -> None:
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None
        self._backlog.clear()
        if self.link is not None:
            self.link.unlink(missing_ok=True)

    def wait_for_reader(self) -> bool:
        """Until a reader has opened the port; False if stopped or unplugged first. A reader that
        already holds it is found at once."""
        with self._lock:
            if self._slave is None:
                return False
            os.close(self._slave)  # with no other end open, the pty reports a hang-up...
            self._slave = None
            master, port = self._master, self.port
        hangup = select.poll()
        hangup.register(master, select.POLLIN)
        while not self.stop.is_set():
            with self._lock:
                if self._master != master:
                    return False  # unplugged meanwhile
                if not any(events & select.POLLHUP for _, events in hangup.poll(0)):  # ...until a reader opens it
                    self._slave = os.open(port, os.O_RDWR | os.O_NOCTTY)  # held again, as plug() holds it
                    break
            self.stop.wait(0.02)
        return not self.stop.wait(READER_SETTLE_S)

    def write(self, data: bytes) -> None:
        """Non-blocking: a reader that does not keep up loses the oldest bytes, as over USB."""
        with self._lock:
            self._write(data)

    def _write(self, data: bytes) -> None:
        if self._master is None:
            self.counters["bytes_unplugged"] += len(data)
            return
        self._backlog += data
        try:
            written = os.write(self._master, self._backlog)
        except BlockingIOError:
            written = 0
        except OSError:
            written = 0
        del self._backlog[:written]
        if len(self._backlog) > self.config.max_backlog_bytes:
            excess = len(self._backlog) - self.config.max_backlog_bytes
            del self._backlog[:excess]
            self.counters["bytes_dropped"] += excess

    def run(self, on_reach: Callable[[dict], None] | None = None,
            corrupt: Callable[[bytes], bytes] | None = None) -> None:
        """Stream rest and reaches at the configured rate until ``stop`` or ``reaches`` are done.

        ``corrupt`` may alter each encoded sample (fault injection in tests)."""
        period = 1.0 / self.config.sample_rate_hz
        rest = round(self.config.rest_s * self.config.sample_rate_hz)
        hold = round(self.config.hold_s * self.config.sample_rate_hz)
        truth = open(self.truth_path, "a", buffering=1) if self.truth_path else None
        if self.config.wait_for_reader:
            self.wait_for_reader()
        start, seq = time.perf_counter(), 0
        unix_start = time.time()  # sample k is due at unix_start + k * period
        mocap = MocapRecorder(self.config.mocap, unix_start, period) if self.config.mocap else None
        reaches = band_reaches(self.config.seed, self.config.device_seed, self.config.plan, self.config.torso)
        try:
            for number, reach in enumerate(reaches):
                if self.stop.is_set() or (self.config.reaches is not None and number >= self.config.reaches):
                    break
                last = number + 1 == self._reach_count()
                frames = played_frames(reach.imu, rest, hold, last)
                torso = played_frames(reach.torso, rest, hold, last) if self.config.torso else None
                if mocap is not None:  # the torso's rigid body too, where the person wears the torso band
                    rotation = None if reach.torso_quat is None else played_frames(reach.torso_quat, rest, hold, last)
                    mocap.add(seq, played_frames(reach.markers_m, rest, hold, last), rotation)
                record = {"reach": number, "first_seq": seq + rest, "onset_seq": seq + rest + reach.onset_frame,
                          "target_cell": reach.target_cell, "target_m": [round(float(v), 6) for v in reach.target_m],
                          "final_wrist_m": [round(float(v), 6) for v in reach.final_wrist_m],
                          "start_unix_s": unix_start + (seq + rest) * period,
                          "end_unix_s": unix_start + (seq + len(frames)) * period, **_torso_truth(reach)}
                if truth is not None:
                    truth.write(json.dumps(record) + "\n")
                if on_reach is not None:
                    on_reach(record)
                for k, values in enumerate(frames):
                    if self.stop.is_set():
                        break
                    delay = start + seq * period - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    data = self._encode(values, None if torso is None else torso[k], seq, seq * period)
                    self.write(corrupt(data) if corrupt else data)
                    self.counters["samples_sent"] += 1
                    seq += 1
            self._drain()
        finally:
            if truth is not None:
                truth.close()
            if mocap is not None:
                mocap.write(seq)

    def _drain(self, timeout_s: float = 2.0) -> None:
        """After the last sample, what a slow reader left in the backlog still goes out (over USB
        it would wait in the host's buffer), for up to ``timeout_s`` or until stopped."""
        deadline = time.perf_counter() + timeout_s
        while not self.stop.is_set() and time.perf_counter() < deadline:
            with self._lock:
                if not self._backlog or self._master is None:
                    return
                self._write(b"")
            self.stop.wait(0.01)

    def _encode(self, values: np.ndarray, torso: np.ndarray | None, seq: int, device_time_s: float) -> bytes:
        if torso is None:  # a two-band device: the encoder's two-band call, byte for byte
            return self.encoder.encode(values, seq, device_time_s)
        return self.encoder.encode(values, seq, device_time_s, torso=torso)

    def _reach_count(self) -> int | None:
        if self.config.reaches is not None:
            return self.config.reaches
        return None if self.config.plan is None else len(self.config.plan)

    def close(self) -> None:
        self.stop.set()
        self.unplug()


def _torso_truth(reach: BandReach) -> dict:
    """The sternum sensor's true rotation to the board (w, x, y, z) at the reach's first and last
    frame, where the torso band is worn: how the body was turned and leaning."""
    if reach.torso_quat is None:
        return {}
    return {f"torso_quat_{when}": [round(float(v), 6) for v in reach.torso_quat[frame]]
            for when, frame in (("first", 0), ("last", -1))}


def _check_writable(path: Path) -> None:
    """Refuse a file that could not be written where it is to be written, as it will be (a hidden
    staging file beside it, then a rename): a folder, or a folder that cannot hold it."""
    if path.is_dir():
        raise InputError(f"{path}: it is a folder; name the motion-capture file to write, e.g. {path / 'take.csv'}")
    staging = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        staging.touch()
        staging.unlink()
    except OSError as error:
        raise InputError(f"{path}: cannot write the motion-capture file there ({error.strerror or error}); "
                         "choose a path in a writable folder") from None
