"""Where samples come from: a serial device (either protocol), or episodes of a dataset replayed.

A source (the ``Source`` protocol) yields ``ImuSample``s and ``Boundary`` events (a replayed
episode starts, the device came back after a disconnect): the pipeline resets the predictor on
each boundary. A serial source that has no sample to give yields ``Waiting`` (what it waits for)
at least every 0.25 s, so the pipeline can tell its subscribers, and give up, while the device is
absent or silent. ``make_source`` builds one from its spec, ``serial:PORT`` or ``replay:DATASET``.
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from threading import Event
from typing import Protocol

from imureach.data.dataset import read_dataset
from imureach.data.schema import IMU_CHANNELS
from imureach.errors import InputError
from imureach.stream.protocol import make_decoder
from imureach.stream.protocol.framed import channels_of_blocks
from imureach.stream.protocol.legacy import LegacyUnits
from imureach.stream.sample import ImuSample


@dataclass(frozen=True)
class Boundary:
    """The samples that follow start afresh; ``truth`` describes a replayed episode (its
    ``donning``, participant/session, changes where the bands were put on again)."""

    reason: str  # "episode" | "reconnect"
    truth: dict = field(default_factory=dict)


class Idle:
    """Yielded by a spinning source while no bytes arrive: the loop may use the time."""


IDLE = Idle()


@dataclass(frozen=True)
class Waiting:
    """Yielded by a source with no sample to give: what it waits for, in words."""

    what: str  # e.g. "serial:/dev/ttyACM0 to open (... No such file or directory ...)"


WAIT_SLICE_S = 0.25  # a source waiting longer (a reconnect backoff) yields Waiting this often


class Source(Protocol):
    """Where samples come from: what the pipeline and the recorder read."""

    description: str  # e.g. "serial:/dev/ttyACM0", in messages and the stream's status
    sample_rate_hz: float
    channels: tuple[str, ...]  # the IMU channels it sends (a framed device may change them)
    counters: Counter[str]
    stop: Event  # set to end the iteration (close() sets it too)

    def __iter__(self) -> Iterator[ImuSample | Boundary | Waiting | Idle]: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class SerialConfig:
    port: str
    protocol: str = "legacy"
    baud: int = 57600  # the original device's rate; ignored by pseudo-terminals
    sample_rate_hz: float = 60.0
    read_timeout_s: float = 0.05
    # "block": sleep in read() until bytes arrive; "spin": poll without sleeping, which keeps the
    # core awake and its caches warm (a sample costs a third as much) at the price of that core
    poll: str = "block"
    reconnect_initial_s: float = 0.1  # backoff doubles up to the maximum while the port is absent
    reconnect_max_s: float = 2.0
    decoder_options: dict = field(default_factory=dict)  # e.g. {"units": LegacyUnits(...)}


class SerialSource:
    """Reads the port, decodes, and survives unplugging: reopens with backoff and carries on."""

    def __init__(self, config: SerialConfig, stop: Event | None = None) -> None:
        if config.poll not in ("block", "spin"):
            raise InputError(f"poll must be 'block' or 'spin', got {config.poll!r}")
        self.config = config
        self.stop = stop or Event()
        self.counters: Counter[str] = Counter()
        self.description = f"serial:{config.port}"
        self.sample_rate_hz = config.sample_rate_hz
        self.decoder = make_decoder(config.protocol, **config.decoder_options)
        self._port = None
        self._last_data_s = 0.0
        self._silent = Waiting(f"samples from {self.description}")
        self._undecodable = Waiting(f"samples from {self.description} (bytes arrive, none decode as {config.protocol})")

    @property
    def channels(self) -> tuple[str, ...]:
        """What the device sends: a framed device says so in every frame, legacy sends all 18."""
        blocks = getattr(self.decoder, "blocks", None)
        return IMU_CHANNELS if blocks is None else channels_of_blocks(blocks)

    def __iter__(self) -> Iterator[ImuSample | Boundary | Idle]:
        import serial

        first = True
        while not self.stop.is_set():
            if self._port is None:
                if not (yield from self._open(serial, first)):
                    return
                if not first:
                    yield Boundary("reconnect")
                first = False
            try:
                data = self._read()
            except (serial.SerialException, OSError, TypeError):
                # TypeError: pyserial's read on a port closed under it (device gone mid-call)
                self.counters["disconnects"] += 1
                self._close()
                continue
            if data:
                received, decoded = time.perf_counter(), False
                for item in self.decoder.feed(data, received):
                    decoded = True
                    yield item
                if not decoded:
                    yield self._undecodable
            elif self.config.poll == "spin":
                yield IDLE
            else:
                yield self._silent

    def _read(self) -> bytes:
        waiting = self._port.in_waiting
        if self.config.poll == "spin":
            if waiting:
                self._last_data_s = time.perf_counter()
                return self._port.read(waiting)
            if time.perf_counter() - self._last_data_s < self.config.read_timeout_s:
                return b""
            # quiet for a while: one blocking read, which is what notices an unplugged device
        data = self._port.read(waiting or 1)
        self._last_data_s = time.perf_counter()
        return data

    def _open(self, serial, first: bool) -> Generator[Waiting, None, bool]:
        """Open the port, retrying with backoff; yields Waiting meanwhile, returns False if stopped."""
        delay = self.config.reconnect_initial_s
        while not self.stop.is_set():
            try:
                self._port = serial.Serial(self.config.port, self.config.baud, timeout=self.config.read_timeout_s)
                if not first:
                    self.counters["reconnects"] += 1
                    self.decoder = _fresh_decoder(self.decoder, self.config)  # resume mid-stream
                return True
            except (serial.SerialException, OSError) as error:
                self.counters["open_failures"] += 1
                waiting = Waiting(f"{self.description} to open ({error})")
                retry = time.perf_counter() + delay
                while not self.stop.is_set():
                    yield waiting
                    left = retry - time.perf_counter()
                    if left <= 0:
                        break
                    self.stop.wait(min(left, WAIT_SLICE_S))
                delay = min(2 * delay, self.config.reconnect_max_s)
        return False

    def _close(self) -> None:
        if self._port is not None:
            try:
                self._port.close()
            except OSError:
                pass
        self._port = None

    def close(self) -> None:
        self.stop.set()
        self._close()


def _fresh_decoder(old, config: SerialConfig):
    """A new decoder for the reconnected stream, keeping the counts of the old one."""
    new = make_decoder(config.protocol, **config.decoder_options)
    new.counters.update(old.counters)
    return new


@dataclass(frozen=True)
class ReplayConfig:
    dataset: Path
    split: str | None = "test"
    episodes: int | None = None  # the first N episodes of the split; all when None
    realtime: bool = False  # pace at the dataset's rate instead of as fast as possible


class ReplaySource:
    """Episodes of a dataset, one sample at a time, each after a Boundary that carries its truth;
    a dataset with the torso band gives each sample its ``torso`` reading, a two-band one None."""

    def __init__(self, config: ReplayConfig, stop: Event | None = None) -> None:
        self.config = config
        self.stop = stop or Event()
        self.counters: Counter[str] = Counter()
        dataset = read_dataset(config.dataset)
        self.description = f"replay:{config.dataset}"
        self.sample_rate_hz = dataset.meta.sample_rate_hz
        self.channels = tuple(c for c in IMU_CHANNELS if c in dataset.meta.channels)
        self._imu = dataset.imu(config.split)
        self._torso = dataset.torso(config.split) if dataset.has_torso else None  # (E, T, 9) float32
        self._target = dataset.frames(("target_x", "target_y", "target_z"), config.split)[:, 0]
        self._index = dataset.episodes(config.split)
        self._donnings = self._index.donnings  # the bands put on once per participant and session
        if config.episodes is not None:
            self._imu = self._imu[: config.episodes]

    def __iter__(self) -> Iterator[ImuSample | Boundary]:
        period = 1.0 / self.sample_rate_hz
        start = time.perf_counter()
        seq = 0
        for episode, imu in enumerate(self._imu):
            yield Boundary("episode", {"episode_index": int(self._index.episode_index[episode]),
                                       "target_m": [float(v) for v in self._target[episode]],
                                       "target_cell": str(self._index.target_cell[episode]),
                                       "donning": str(self._donnings[episode])})
            torso = [None] * len(imu) if self._torso is None else self._torso[episode]
            for values, sternum in zip(imu, torso):
                if self.stop.is_set():
                    return
                if self.config.realtime:
                    _sleep_until(start + seq * period)
                yield ImuSample(values=values, received_s=time.perf_counter(), seq=seq % 65536,
                                device_time_s=seq * period, torso=sternum)
                seq += 1

    def close(self) -> None:
        self.stop.set()


def _sleep_until(deadline: float) -> None:
    remaining = deadline - time.perf_counter()
    if remaining > 0:
        time.sleep(remaining)


# the source kinds, as written in a spec, with how a user writes them
SOURCE_USAGE = {"serial": "serial:PORT (e.g. serial:/dev/ttyACM0)", "replay": "replay:DATASET_FOLDER"}


def make_source(spec: str, stop: Event | None = None, serial: SerialConfig = SerialConfig(port=""),
                replay: ReplayConfig = ReplayConfig(dataset=Path()),
                kinds: tuple[str, ...] = tuple(SOURCE_USAGE)) -> Source:
    """The source of ``spec``: ``serial:PORT`` (``serial`` gives the other settings) or
    ``replay:DATASET`` (``replay`` gives them), of the ``kinds`` the caller takes."""
    kind, _, where = spec.partition(":")
    if kind in kinds and where:
        if kind == "serial":
            return SerialSource(dataclasses.replace(serial, port=where), stop)
        if kind == "replay":
            return ReplaySource(dataclasses.replace(replay, dataset=Path(where)), stop)
    usage = " or ".join(SOURCE_USAGE[k] for k in kinds)
    raise InputError(f"--source {spec!r}: use {usage}")


def decoder_options(protocol: str, legacy_units: str) -> dict:
    """A serial decoder's options: for legacy, the units of its gyro, accel and mag values,
    written "gyro,accel,mag" (e.g. "deg/s,g,mG")."""
    if protocol != "legacy":
        return {}
    gyro, accel, mag = (legacy_units.split(",") + ["", "", ""])[:3]
    return {"units": LegacyUnits(gyro=gyro, accel=accel, mag=mag)}
