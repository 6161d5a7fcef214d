"""The Franka Emika Panda: its kinematics (roboticstoolbox-python's bundled URDF model, loaded
offline), its published limits, and where it stands in the board frame.

Limits: Franka Emika, "Robot and interface specifications" (FCI documentation, Panda datasheet),
joint space, per joint 1..7. The position limits equal those in the bundled URDF (checked in
the tests).
"""

from __future__ import annotations

import atexit
import gc
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from imureach.errors import InputError

# rad; Franka datasheet
Q_MIN = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
Q_MAX = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
# rad/s, rad/s^2, rad/s^3; Franka datasheet
V_MAX = np.array([2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100])
A_MAX = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
J_MAX = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])
DOF = 7

# A seed for the home posture: elbow up, the hand in front of the base (rtb's "ready" pose).
_HOME_SEED = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, np.pi / 4])


@dataclass(frozen=True)
class PandaMount:
    """The robot's base in the board frame: across the shared workspace from the person.

    The base stands at ``base_m`` (board frame, m: behind the board plane, y > 0, below the
    board's centre as on a table) and faces the person: its x axis points along the board's -y.
    """

    base_m: tuple[float, float, float] = (0.0, 0.50, -0.35)
    home_tcp_m: tuple[float, float, float] = (0.0, 0.12, 0.0)  # where the hand waits, board frame

    def __post_init__(self) -> None:
        if self.base_m[1] <= 0:
            raise InputError(f"robot base y = {self.base_m[1]} m: the robot stands across the board from the "
                             "person, at y > 0 (e.g. 0.5)")

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) base axes as columns, in the board frame: x_base = -y, y_base = +x, z_base = +z."""
        return np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


# BaseRobot's class-level lru_cache methods, checked against roboticstoolbox-python 1.5.0 (the
# pinned version; a test fails if one is missing): recheck when the pin moves
_RTB_CACHES = ("get_path", "_getlink", "_get_limit_links", "ets")


def _release_kinematics_caches() -> None:
    """roboticstoolbox memoises its path and ETS look-ups per robot in class-level lru_caches;
    left for interpreter shutdown, the C objects they hold are reported as leaked by nanobind
    (dozens of lines on stderr). Clearing them at exit frees the objects normally."""
    from roboticstoolbox.robot.BaseRobot import BaseRobot

    for name in _RTB_CACHES:
        cached = getattr(BaseRobot, name, None)
        if hasattr(cached, "cache_clear"):
            cached.cache_clear()
    gc.collect()


class Panda:
    """Forward and inverse kinematics of the Panda's hand (TCP between the fingers), board frame."""

    def __init__(self, mount: PandaMount = PandaMount()) -> None:
        self.mount = mount
        self._base = np.asarray(mount.base_m, dtype=float)
        self._rotation = mount.rotation

    @cached_property
    def model(self):
        try:
            import roboticstoolbox as rtb
        except ImportError:
            raise InputError("the robot needs roboticstoolbox-python: pip install -e . (it is a dependency)") from None
        atexit.register(_release_kinematics_caches)
        return rtb.models.Panda()  # URDF and meshes ship in the rtb-data wheel: nothing is downloaded

    @cached_property
    def home_q(self) -> np.ndarray:
        """(7,) rad: the posture with the hand at ``mount.home_tcp_m``."""
        q = self.ik(np.asarray(self.mount.home_tcp_m), _HOME_SEED)
        if q is None:
            raise InputError(f"the robot cannot reach its home {self.mount.home_tcp_m} from base {self.mount.base_m}; "
                             "move the base or the home point")
        return q

    def tcp(self, q: np.ndarray) -> np.ndarray:
        """(3,) m, board frame: the hand's position at joints ``q`` (7,) rad."""
        return self._rotation @ self.model.fkine(q).A[:3, 3] + self._base

    def ik(self, position_m: np.ndarray, q0: np.ndarray, q_min: np.ndarray = Q_MIN,
           q_max: np.ndarray = Q_MAX) -> np.ndarray | None:
        """(7,) rad joints putting the hand at ``position_m`` (3,) m, board frame, found from ``q0``
        (Levenberg-Marquardt, one deterministic search), within [q_min, q_max]; None if none is found.

        Position only: the hand's orientation is left to the arm's redundancy, so the solution
        stays close to ``q0`` and the arm moves little between nearby goals.
        """
        local = self._rotation.T @ (np.asarray(position_m, dtype=float) - self._base)
        goal = np.eye(4)
        goal[:3, 3] = local
        solution = self.model.ik_LM(goal, q0=np.asarray(q0, dtype=float), ilimit=60, slimit=1, tol=1e-10,
                                    mask=np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0]), joint_limits=False)
        q = np.asarray(solution.q, dtype=float)
        if not solution.success or np.any(q < q_min) or np.any(q > q_max):
            return None
        if np.linalg.norm(self.tcp(q) - position_m) > 1e-3:
            return None
        return q


def link_points(panda: Panda, q: np.ndarray) -> np.ndarray:
    """(L, 3) m, board frame: the base, each joint's frame origin and the hand, for drawing."""
    frames = panda.model.fkine_all(q)
    local = np.array([frame.t for frame in frames])
    return np.vstack([np.asarray(panda.mount.base_m), local @ panda.mount.rotation.T + np.asarray(panda.mount.base_m),
                      panda.tcp(q)])
