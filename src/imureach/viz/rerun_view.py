"""A live 3-D picture of what the system believes, as a rerun recording (docs/view.md): the board,
the estimated wrist and its trail, the arm where its joints are known, the predicted target and
its uncertainty, the truth where known, and the robot; on the device's time and the sample's
sequence number.

Every field is read as the listener reads an untrusted message (``imureach.stream.listen``):
a position that is not three finite numbers is left out of the picture, never an error. An
entity whose value goes (no target before a window is full, the robot back home) is drawn
empty from then on.

For any caller, two lines::

    view = RerunView(ViewConfig(sinks=SinkConfig(save=Path("run.rrd"))))
    ... view.log_prediction(message) (and log_truth, log_robot) ...; view.close()
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from imureach.data.board import Board
from imureach.errors import InputError
from imureach.viz.rerun_scene import (
    ARM,
    DEVICE_TIME,
    EVENTS,
    PALM_BREADTH_M,
    PREDICTED_CELL,
    RECEIVED_TIME,
    ROBOT_GOAL,
    ROBOT_LINKS,
    ROBOT_TARGET,
    ROBOT_TCP,
    ROBOT_TIME,
    SEQ,
    TARGET,
    TARGET_SPREAD,
    TRAIL,
    TRUE_CELL,
    TRUE_FINAL_WRIST,
    TRUE_TARGET,
    TRUE_WRIST,
    WRIST,
    blueprint,
    cell_half_size,
    joints,
    seconds,
    static_scene,
    xyz,
)
from imureach.viz.rerun_setup import SinkConfig, open_sinks, rerun_module

NO_POINTS = np.empty((0, 3), np.float32)


@dataclass(frozen=True)
class ViewConfig:
    sinks: SinkConfig
    board: Board = field(default_factory=Board)  # the model's board (its checkpoint's) where known
    trail_samples: int = 120  # the wrist's trail: the current reach's last 2 s at 60 Hz
    # a shoulder given at run time ((x, y, z) m, board frame; `stream --shoulder`): the arm is
    # drawn from it to the wrist. A message's own shoulder_m, if it has one, comes first
    shoulder_m: tuple[float, float, float] | None = None
    application_id: str = "imureach"

    def __post_init__(self) -> None:
        if self.trail_samples < 1:
            raise InputError(f"trail_samples must be at least 1, got {self.trail_samples}")
        if self.shoulder_m is not None and xyz(list(self.shoulder_m)) is None:
            raise InputError(f"shoulder_m must be three finite coordinates in m, got {self.shoulder_m!r}")


class RerunView:
    """One recording: ``log_prediction`` per message, ``log_truth`` when a reach's truth is known,
    ``log_robot`` per control cycle, ``close`` at the end (writes the file's footer)."""

    def __init__(self, config: ViewConfig, panda=None) -> None:
        self.config = config
        self._rr = rr = rerun_module()
        self.recording = rr.RecordingStream(config.application_id)
        open_sinks(rr, self.recording, config.sinks, blueprint())
        for path, archetype in static_scene(rr, config.board).items():
            self.recording.log(path, archetype, static=True)
        self._panda = panda  # imureach.robot.panda.Panda, made on the first joints received
        self._trail: deque[list[float]] = deque(maxlen=config.trail_samples)
        self._times: dict[str, tuple[str, float | int]] = {}  # the newest prediction's, for the robot's lines
        self._shown: set[str] = set()  # entities drawn now (drawn empty once when their value goes)
        self._cells: dict[str, str] = {}  # the cell each cell entity shows now
        self._truth: dict | None = None

    def log_prediction(self, message: Mapping) -> None:
        """One prediction message (imureach.prediction/1 or /2, or any dict: unreadable fields are skipped)."""
        self._set_times(message)
        flags = message.get("flags")
        if isinstance(flags, list) and "onset" in flags:
            self._trail.clear()  # the trail is the current reach's path
            self._text(f"reach {message.get('reach')}: motion onset")
        wrist = xyz(message.get("wrist_m"))
        self._log_wrist(wrist)
        self._log_arm(wrist, xyz(message.get("shoulder_m")) or self.config.shoulder_m, xyz(message.get("elbow_m")))
        self._log_target(xyz(message.get("target_m")), xyz(message.get("target_sd_m")), message.get("target_cell"))

    def log_stream(self, message: Mapping, truth: Mapping | None) -> None:
        """A prediction and its episode's truth: the streaming pipeline's ``on_message``."""
        self.log_prediction(message)
        self.log_truth(truth)

    def log_status(self, message: Mapping) -> None:
        """The stream's status (imureach.status/1) as a line of the event log."""
        state, waiting = message.get("state"), message.get("waiting_for")
        if isinstance(state, str) and isinstance(waiting, str):
            self._text(f"stream {state[:64]}: {waiting[:200]}")

    def _set_times(self, message: Mapping) -> None:
        device_time, seq = seconds(message.get("device_time_s")), message.get("seq")
        received = seconds(message.get("received_s"))
        self._times = {}
        if device_time is not None:
            self._times[DEVICE_TIME] = ("duration", device_time)
        if received is not None:
            self._times[RECEIVED_TIME] = ("duration", received)
        if isinstance(seq, int) and not isinstance(seq, bool) and abs(seq) < 2**63:
            self._times[SEQ] = ("sequence", seq)
        self._apply_times()

    def _apply_times(self, **extra: tuple[str, float | int]) -> None:
        self.recording.reset_time()
        for timeline, (kind, value) in {**self._times, **extra}.items():
            self.recording.set_time(timeline, **{kind: value})

    def _log_wrist(self, wrist: list[float] | None) -> None:
        self._point(WRIST, wrist)
        if wrist is not None:
            self._trail.append(wrist)
        self._strip(TRAIL, list(self._trail) if wrist is not None and len(self._trail) > 1 else None)

    def _log_arm(self, wrist, shoulder, elbow) -> None:
        known = [p for p in (shoulder, elbow) if p is not None]
        self._strip(ARM, known + [wrist] if wrist is not None and known else None)

    def _log_target(self, target, spread, cell) -> None:
        self._point(TARGET, target)
        self._cell(PREDICTED_CELL, cell if target is not None else None)
        if target is None:
            return self._empty(TARGET_SPREAD, lambda: self._rr.Ellipsoids3D(centers=NO_POINTS, half_sizes=NO_POINTS))
        half_sizes = spread if spread is not None and min(spread) > 0 else [PALM_BREADTH_M] * 3
        self._log(TARGET_SPREAD, self._rr.Ellipsoids3D(centers=[target], half_sizes=[half_sizes]))

    def log_truth(self, truth: Mapping | None) -> None:
        """What is known to be true (a device's truth line, a replayed episode's truth): ``target_m``,
        ``final_wrist_m``, ``target_cell``, and a per-sample ``wrist_m`` where one is known. Drawn
        at the newest prediction's time, and again only when it changes."""
        if not truth or truth == self._truth:
            return
        self._truth = dict(truth)
        self._apply_times()
        for path, key in ((TRUE_TARGET, "target_m"), (TRUE_FINAL_WRIST, "final_wrist_m"), (TRUE_WRIST, "wrist_m")):
            self._point(path, xyz(truth.get(key)))
        self._cell(TRUE_CELL, truth.get("target_cell"))

    def log_robot(self, state: Mapping) -> None:
        """One robot state: `imureach robot`'s log line (``time_s``, ``q``, ``tcp_m``, ``goal_m``,
        ``target_m``) or ``dataclasses.asdict(RobotState)``; on the robot's clock and at the newest
        prediction's time. The links are drawn from the joints through the Panda's kinematics."""
        robot_time = seconds(state.get("time_s"))
        self._apply_times(**({ROBOT_TIME: ("duration", robot_time)} if robot_time is not None else {}))
        for path, key in ((ROBOT_TCP, "tcp_m"), (ROBOT_GOAL, "goal_m"), (ROBOT_TARGET, "target_m")):
            self._point(path, xyz(state.get(key)))
        q = joints(state.get("q"))
        self._strip(ROBOT_LINKS, None if q is None else self._links(q))

    def _links(self, q: np.ndarray) -> np.ndarray:
        """(L, 3) float32 m, board frame: the base, each joint frame and the hand."""
        from imureach.robot.panda import Panda, link_points

        if self._panda is None:
            self._panda = Panda()
        return link_points(self._panda, q).astype(np.float32)

    def _point(self, path: str, position: list[float] | None) -> None:
        if position is None:
            return self._empty(path, lambda: self._rr.Points3D(NO_POINTS))
        self._log(path, self._rr.Points3D(np.array([position], np.float32)))

    def _strip(self, path: str, points) -> None:
        if points is None:
            return self._empty(path, lambda: self._rr.LineStrips3D([]))
        self._log(path, self._rr.LineStrips3D([np.asarray(points, np.float32)]))

    def _cell(self, path: str, cell) -> None:
        """A cell of the board, filled; logged when it changes."""
        board = self.config.board
        name = cell if isinstance(cell, str) and cell in board.cell_names() else None
        if name == self._cells.get(path):
            return
        self._cells[path] = name
        boxes = ([board.cell_centre(name)], [cell_half_size(board)], [name]) if name else (NO_POINTS, NO_POINTS, [])
        self.recording.log(path, self._rr.Boxes3D(centers=boxes[0], half_sizes=boxes[1], labels=boxes[2]))

    def _text(self, line: str) -> None:
        self.recording.log(EVENTS, self._rr.TextLog(line))

    def _log(self, path: str, archetype) -> None:
        self.recording.log(path, archetype)
        self._shown.add(path)

    def _empty(self, path: str, empty: Callable[[], object]) -> None:
        """``empty()`` (an archetype of no instances) at ``path`` once, when its value goes: not on every sample."""
        if path in self._shown:
            self.recording.log(path, empty())
            self._shown.discard(path)

    def close(self) -> None:
        """Send what is buffered and close the sinks (an .rrd file gets its footer)."""
        self.recording.flush()
        self.recording.disconnect()
