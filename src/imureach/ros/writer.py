"""An MCAP file of ROS 2 messages (CDR, ros2msg schemas), written with ``mcap-ros2-support``:
the topics of docs/ros.md, one call per sample. Imports nothing of training or recording."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import BinaryIO

import numpy as np

from imureach.data.board import Board
from imureach.data.schema import BANDS, TORSO_BAND
from imureach.errors import InputError
from imureach.ros import messages
from imureach.ros.msgdefs import IMU, MAGNETIC_FIELD, POINT_STAMPED, STRING, TF_MESSAGE, definition

MAGIC = b"\x89MCAP0\r\n"  # the first bytes of every MCAP file
INSTALL = "pip install 'imureach[ros]' (or: pip install mcap mcap-ros2-support)"
TF_TOPIC = "/tf"
EPISODE_TOPIC = "/imureach/episode"  # std_msgs/String, JSON: which episode starts here (exports)
PREDICTED_WRIST_TOPIC = "/imureach/prediction/wrist"  # the stream's estimate
PREDICTED_TARGET_TOPIC = "/imureach/prediction/target"
TRUE_WRIST_TOPIC = "/imureach/truth/wrist"  # a dataset's motion-capture wrist marker
TRUE_TARGET_TOPIC = "/imureach/truth/target"  # a dataset's label: the intended final wrist position


def imu_topic(band: str) -> str:
    return f"/imureach/{band}/imu"


def mag_topic(band: str) -> str:
    return f"/imureach/{band}/mag"


def check_mcap_path(path: Path, what: str = "mcap") -> None:
    """Refuse, before anything is written, a path the file cannot go to or must not replace: an
    existing MCAP file is replaced, anything else in its place is kept."""
    if path.is_dir():
        raise InputError(f"{what}: {path} is a folder; name a file inside it, e.g. {path / 'stream.mcap'}")
    if path.suffix != ".mcap":
        raise InputError(f"{what}: {path} does not end in .mcap (Foxglove, ros2 bag and MCAP readers tell the "
                         f"format by it); name it e.g. {path.with_suffix('.mcap')}")
    if not path.parent.is_dir():
        raise InputError(f"{what}: the folder {path.parent} does not exist; create it (mkdir -p {path.parent}) "
                         "or choose another path")
    if path.exists() and not _is_mcap(path):
        raise InputError(f"{what}: {path} exists and is not an MCAP file; choose another name "
                         "(only an existing MCAP file is replaced)")


def _is_mcap(path: Path) -> bool:
    with open(path, "rb") as handle:
        return handle.read(len(MAGIC)) == MAGIC


def require_mcap():
    """The MCAP writer of ROS 2 messages, or an InputError with the install command."""
    try:
        from mcap_ros2.writer import Writer
    except ImportError:
        raise InputError(f"writing MCAP files needs the mcap and mcap-ros2-support packages: {INSTALL}") from None
    return Writer


class McapLog:
    """ROS 2 messages into an open binary stream: ``sample`` for the 18 IMU channels of both
    bands, ``point`` for a position, ``transform`` for the board. ``finish`` writes the summary
    (the index readers seek with); until then every finished chunk is complete on its own."""

    def __init__(self, stream: BinaryIO, chunk_size: int = 1 << 20) -> None:
        self._writer = require_mcap()(stream, chunk_size=chunk_size)
        self._schemas = {name: self._writer.register_msgdef(name, definition(name))
                         for name in (IMU, MAGNETIC_FIELD, POINT_STAMPED, TF_MESSAGE, STRING)}
        self.counts: Counter[str] = Counter()  # messages per topic

    def write(self, topic: str, type_name: str, message: dict, stamp_ns: int) -> None:
        """One message; its log time is its stamp (ns, Unix clock)."""
        self._writer.write_message(topic, self._schemas[type_name], message, log_time=stamp_ns,
                                   publish_time=stamp_ns, sequence=self.counts[topic])
        self.counts[topic] += 1

    def sample(self, stamp_ns: int, values: np.ndarray, torso: np.ndarray | None = None) -> None:
        """(18,) float, IMU_CHANNELS order, dataset units (rad/s, m/s^2, uT): each band's Imu
        and MagneticField; ``torso`` (9,) in TORSO_CHANNELS order, the torso band's, where the
        sample has it (a message whose values the sample lacks, NaN, is left out: the gap)."""
        for band in BANDS:
            gyro, accel, mag = messages.band_slices(band)
            self.write(imu_topic(band), IMU, messages.imu(stamp_ns, band, values[gyro], values[accel]), stamp_ns)
            self.write(mag_topic(band), MAGNETIC_FIELD, messages.magnetic_field(stamp_ns, band, values[mag]),
                       stamp_ns)
        if torso is not None:
            self._torso(stamp_ns, torso)

    def _torso(self, stamp_ns: int, torso: np.ndarray) -> None:
        gyro, accel, mag = torso[0:3], torso[3:6], torso[6:9]
        if np.isfinite(torso[0:6]).all():
            self.write(imu_topic(TORSO_BAND), IMU, messages.imu(stamp_ns, TORSO_BAND, gyro, accel), stamp_ns)
        if np.isfinite(mag).all():
            self.write(mag_topic(TORSO_BAND), MAGNETIC_FIELD, messages.magnetic_field(stamp_ns, TORSO_BAND, mag),
                       stamp_ns)

    def point(self, topic: str, stamp_ns: int, xyz_m) -> None:
        self.write(topic, POINT_STAMPED, messages.point_stamped(stamp_ns, xyz_m), stamp_ns)

    def transform(self, stamp_ns: int, board: Board) -> None:
        self.write(TF_TOPIC, TF_MESSAGE, messages.board_transform(stamp_ns, board), stamp_ns)

    def note(self, topic: str, stamp_ns: int, text: str) -> None:
        self.write(topic, STRING, {"data": text}, stamp_ns)

    def finish(self) -> None:
        self._writer.finish()
