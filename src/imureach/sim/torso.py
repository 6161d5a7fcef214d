"""The torso and the optional sternum band: the trunk's heading and posture from the stance, its
lean and axial rotation during the reach, and postural sway (docs/simulator.md, Torso band).

The arm's motion is drawn first and left as it is: the trunk's rotation is *derived* from the
shift of the reaching shoulder that the reach plan already applies (``ReachPlan.trunk_shift``, on
the same minimum-jerk time course) and from the whole body's postural sway, so switching the band
on changes no arm reading, marker or target.

Torso segment frame: x up along the trunk, y to the person's right, z forward (out of the chest),
origin at the trunk's pivot, the midpoint of the hip joints. The band's nominal axes are these.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imureach.data.board import Board
from imureach.sim.body import STANDING_SHOULDER, Bodies
from imureach.sim.config import StanceConfig, TorsoConfig
from imureach.sim.imu import Mounts
from imureach.sim.reach import ReachPlan, postural_sway, trunk_lean
from imureach.sim.rotations import frame_from_axes, from_rotation_vector, normalize, rot_x, rot_y, rot_z

TORSO_STREAMS = ("torso_posture", "torso_donning", "torso_device", "torso_noise")
UP = np.array([0.0, 0.0, 1.0])
# the segment frame of an upright torso facing the board (+y): x up, y right (+x), z forward (+y)
UPRIGHT = frame_from_axes(UP, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))


@dataclass(frozen=True)
class TorsoPlan:
    """Per-episode trunk motion, (E, ...) arrays, board frame."""

    stance: np.ndarray  # (E,) str: "facing", "turned" or "sitting"
    rest: np.ndarray  # (E, 3, 3) segment to board at rest: the stance's heading and the upright posture
    pivot: np.ndarray  # (E, 3) m, the hip joints' midpoint
    shoulder_offset_m: np.ndarray  # (E, 3) the reaching shoulder in the segment frame at rest
    bend: np.ndarray  # (E, 3) rad, rotation vector of flexion and side bend at the lean's end
    twist_rad: np.ndarray  # (E,) axial rotation about the vertical at the lean's end, + counter-clockwise
    sway_lever_m: np.ndarray  # (E,) shoulder above the sway's pivot: the ankles standing, the hips sitting


def sample_torso(bodies: Bodies, plan: ReachPlan, height_m: np.ndarray, board: Board, stance: StanceConfig,
                 config: TorsoConfig, rng: np.random.Generator) -> TorsoPlan:
    """The trunk of each episode, consistent with the plan's shoulder (rest place, shift, sway)."""
    n = len(height_m)
    trunk_m = (STANDING_SHOULDER - config.hip_height) * height_m  # hip joint to shoulder joint
    half_width = stance.shoulder_width_m / 2
    flexion, side_tilt = np.deg2rad(rng.normal(0.0, config.rest_tilt_std_deg, (2, n)))
    rest = rot_z(bodies.yaw_rad) @ rot_x(-flexion) @ rot_y(side_tilt) @ UPRIGHT
    shoulder = np.stack([trunk_m, plan.side * half_width, np.zeros(n)], axis=1)
    pivot = plan.shoulder_rest - np.einsum("eij,ej->ei", rest, shoulder)
    bend, twist = _lean(plan, trunk_m, half_width, rng.uniform(*config.axial_share, n))
    above_floor = plan.shoulder_rest[:, 2] + board.centre_height_m
    lever = np.where(bodies.stance == "sitting", trunk_m, above_floor - config.ankle_height * height_m)
    return TorsoPlan(bodies.stance, rest, pivot, shoulder, bend, twist, lever)


def _lean(plan: ReachPlan, trunk_m: np.ndarray, half_width: float, axial_share: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """The trunk rotation that moves the reaching shoulder as ``plan.trunk_shift`` does horizontally:
    ``axial_share`` of its forward part by axial rotation about the spine (the shoulder is
    ``half_width`` beside it), the rest of it and its sideways part by bending at the hips (the
    shoulder ``trunk_m`` above them). Its vertical part is the shoulder girdle's, not the trunk's."""
    forward = plan.forward
    right = np.cross(forward, UP)
    ahead = np.sum(plan.trunk_shift * forward, axis=1)
    aside = np.sum(plan.trunk_shift * right, axis=1)
    twist = plan.side * np.arctan2(axial_share * ahead, half_width)  # the reaching shoulder goes forward
    tip = ((1.0 - axial_share) * ahead)[:, None] * forward + aside[:, None] * right
    size = np.linalg.norm(tip, axis=1)
    axis = normalize(np.cross(UP, tip) + 1e-12 * right)  # any axis where there is no bend
    return axis * np.arctan2(size, trunk_m)[:, None], twist


def _horizontal_sway(plan: ReachPlan, t: np.ndarray) -> np.ndarray:
    sway = postural_sway(plan, t)
    return sway - sway[..., 2:] * UP


def torso_rotation(torso: TorsoPlan, plan: ReachPlan, t: np.ndarray) -> np.ndarray:
    """(E, K, 3, 3) segment to board at times t (E, K), s: twist, then bend, then sway, on the rest."""
    lean = trunk_lean(plan, t)[..., None]
    # sway rocks the body as an inverted pendulum, so that the shoulder moves as the arm's sway moves it
    rock = np.cross(UP, _horizontal_sway(plan, t)) / torso.sway_lever_m[:, None, None]
    twist = rot_z(lean[..., 0] * torso.twist_rad[:, None])
    reach = from_rotation_vector(lean * torso.bend[:, None, :]) @ twist
    return from_rotation_vector(rock) @ reach @ torso.rest[:, None]


def pivot_path(torso: TorsoPlan, plan: ReachPlan, t: np.ndarray) -> np.ndarray:
    """(E, K, 3) m, the hips at times t (E, K), s: swaying less than the shoulder, below it on the
    pendulum (not at all, sideways, sitting on the stool)."""
    below = (torso.shoulder_offset_m[:, 0] / torso.sway_lever_m)[:, None, None]
    return torso.pivot[:, None, :] + postural_sway(plan, t) - below * _horizontal_sway(plan, t)


def sternum_poses(torso: TorsoPlan, plan: ReachPlan, mount: Mounts, times: list[np.ndarray]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The band's orientation (3, E, K, 3, 3), sensor to board, and position (3, E, K, 3) m, at the
    three ``times`` (E, K) s: t - h, t, t + h. The band rides the trunk."""
    rotations, positions = [], []
    for t in times:
        segment = torso_rotation(torso, plan, t)
        rotations.append(segment @ mount.rotation[:, None])
        lever = np.einsum("ekij,ej->eki", segment, mount.offset_m)
        positions.append(pivot_path(torso, plan, t) + lever)
    return np.stack(rotations), np.stack(positions)


def sample_sternum_mounts(session: np.ndarray, height_m: np.ndarray, config: TorsoConfig,
                          rng: np.random.Generator) -> Mounts:
    """Each session's donning of the band on the sternum: turned on the chest, slanted, tilted,
    shifted up or down; its face ``chest_depth_m`` in front of the hips' frontal plane."""
    sessions, inverse = np.unique(session, return_inverse=True)
    turn, slant, tilt = np.deg2rad(rng.normal(0.0, 1.0, (3, len(sessions))) * np.array(
        [[config.mount_turn_std_deg], [config.mount_slant_std_deg], [config.mount_tilt_std_deg]]))[:, inverse]
    shift = rng.normal(0.0, config.mount_shift_std_m, len(sessions))[inverse]
    rotation = rot_x(turn) @ rot_y(tilt) @ rot_z(slant)
    up = (config.sternum_height - config.hip_height) * height_m + shift
    offset = np.stack([up, np.zeros_like(up), np.full_like(up, config.chest_depth_m)], axis=1)
    return Mounts(rotation=rotation, offset_m=offset)
