"""Where the person is: stance and torso orientation per reach, and the arm's rest poses."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from imureach.data.board import Board
from imureach.sim.config import StanceConfig

STANCES = ("facing", "turned", "sitting")
REFERENCE_ARM_M = 0.575  # rest poses below are for participant 1's arm; others scale with arm length


@dataclass(frozen=True)
class RestPose:
    """A start pose: wrist offset from the shoulder in torso axes, scaled by arm length."""

    outward_m: float  # along the reaching arm's lateral side (negative: towards the midline)
    forward_m: float
    up_m: float
    swivel_deg: tuple[float, float]  # mean, std
    pronation_deg: tuple[float, float]


REST_POSES: dict[str, RestPose] = {
    "hanging": RestPose(0.04, 0.06, -0.50, (15.0, 10.0), (0.0, 15.0)),
    "hip": RestPose(0.07, 0.02, -0.40, (60.0, 12.0), (30.0, 15.0)),
    "belly": RestPose(-0.16, 0.20, -0.38, (35.0, 10.0), (80.0, 12.0)),
    "chest": RestPose(-0.15, 0.17, -0.12, (45.0, 10.0), (80.0, 12.0)),
}
REST_POSE_STD_M = 0.025


@dataclass(frozen=True)
class Bodies:
    """Per-episode body placement, (E, ...) arrays, board frame."""

    stance: np.ndarray  # str
    yaw_rad: np.ndarray  # torso yaw about z; 0 = facing the board, + turns the right shoulder in
    forward: np.ndarray  # (E, 3) torso forward, horizontal unit vector
    outward: np.ndarray  # (E, 3) lateral direction of the reaching arm's side
    shoulder: np.ndarray  # (E, 3) m, reaching shoulder at rest


STANDING_SHOULDER = 0.818  # shoulder joint above the floor, of body height (Drillis & Contini)
SEATED_SHOULDER = 0.34  # shoulder joint above the seat, of body height


def shoulder_height_m(height_m: np.ndarray, sitting: np.ndarray, config: StanceConfig) -> np.ndarray:
    """Shoulder above the floor (m): anthropometric fractions of body height (Drillis & Contini)."""
    return np.where(sitting, config.seat_height_m + SEATED_SHOULDER * height_m, STANDING_SHOULDER * height_m)


def stance_blocks(session: np.ndarray, block_reaches: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """(E,) int: each episode's stance block, in episode order; a session starts a new block, and
    each block lasts a number of reaches drawn uniformly in ``block_reaches`` (fewest, most)."""
    low, high = block_reaches
    block = np.zeros(len(session), dtype=int)
    current, left = -1, 0
    for e in range(len(session)):
        if left == 0 or (e > 0 and session[e] != session[e - 1]):
            current, left = current + 1, int(rng.integers(low, high + 1))
        block[e] = current
        left -= 1
    return block


def sample_bodies(
    height_m: np.ndarray, side: np.ndarray, board: Board, config: StanceConfig, rng: np.random.Generator,
    arm_m: np.ndarray | None = None, block: np.ndarray | None = None,
) -> Bodies:
    """Draw a stance per episode, or per stance ``block`` ((E,) int, from ``stance_blocks``) and
    kept by its episodes. ``side`` is +1 for a right arm, -1 for a left arm; ``arm_m`` (upper arm +
    forearm, m) scales the distance from the board where the config says so."""
    if block is not None:
        first = np.unique(block, return_index=True)[1]  # a block's person is its first episode's
        drawn = sample_bodies(height_m[first], side[first], board, config, rng,
                              None if arm_m is None else np.asarray(arm_m)[first])
        index = np.searchsorted(np.unique(block), block)
        return Bodies(*(getattr(drawn, f)[index] for f in Bodies.__dataclass_fields__))
    n = len(height_m)
    stance = rng.choice(np.array(STANCES, dtype=object), size=n, p=[config.p_facing, config.p_turned, config.p_sitting])
    turned = np.deg2rad(rng.uniform(config.turned_min_deg, config.turned_max_deg, n))
    jitter = np.deg2rad(rng.normal(0.0, config.facing_yaw_std_deg, n))
    yaw = np.where(stance == "turned", side * turned, jitter)
    forward = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros(n)], axis=1)
    right = np.stack([np.cos(yaw), np.sin(yaw), np.zeros(n)], axis=1)
    # A person turned sideways stands towards the board's end, so that the board lies in front.
    shoulder = np.stack(
        [
            rng.uniform(*config.shoulder_lateral_m, n) - config.turned_backoff_m * forward[:, 0],
            -rng.uniform(*config.shoulder_distance_m, n) * _distance_scale(config, arm_m, n),
            shoulder_height_m(height_m, stance == "sitting", config) - board.centre_height_m,
        ],
        axis=1,
    )
    return Bodies(stance, yaw, forward, side[:, None] * right, shoulder)


def _distance_scale(config: StanceConfig, arm_m: np.ndarray | None, n: int) -> np.ndarray | float:
    if not config.distance_scales_with_arm:
        return 1.0
    if arm_m is None:
        raise ValueError("stance: distance_scales_with_arm needs each episode's arm length")
    return np.asarray(arm_m, dtype=np.float64) / REFERENCE_ARM_M


@dataclass(frozen=True)
class RestStates:
    pose: np.ndarray  # (E,) str, name in REST_POSES
    wrist: np.ndarray  # (E, 3) m
    swivel_rad: np.ndarray  # (E,)
    pronation_rad: np.ndarray  # (E,)


def sample_rest(bodies: Bodies, arm_m: np.ndarray, rng: np.random.Generator) -> RestStates:
    """Draw a start pose per episode: hand at the hip, on the chest or belly, or hanging."""
    n = len(arm_m)
    names = np.array(list(REST_POSES), dtype=object)
    index = rng.integers(len(names), size=n)
    table = np.array([[p.outward_m, p.forward_m, p.up_m] for p in REST_POSES.values()])
    scale = (arm_m / REFERENCE_ARM_M)[:, None]
    local = (table[index] + rng.normal(0.0, REST_POSE_STD_M, (n, 3))) * scale
    # keep the elbow off full extension and the hand off the shoulder
    length = np.linalg.norm(local, axis=1, keepdims=True)
    local *= np.clip(length, 0.35 * arm_m[:, None], 0.93 * arm_m[:, None]) / length
    up = np.array([0.0, 0.0, 1.0])
    wrist = bodies.shoulder + local[:, :1] * bodies.outward + local[:, 1:2] * bodies.forward + local[:, 2:] * up
    swivel = np.array([p.swivel_deg for p in REST_POSES.values()])[index]
    pronation = np.array([p.pronation_deg for p in REST_POSES.values()])[index]
    return RestStates(
        pose=names[index],
        wrist=wrist,
        swivel_rad=np.deg2rad(rng.normal(swivel[:, 0], swivel[:, 1])),
        pronation_rad=np.deg2rad(rng.normal(pronation[:, 0], pronation[:, 1])),
    )


def step_back_from_board(bodies: Bodies, rest: RestStates, clearance_m: float = 0.08) -> tuple[Bodies, RestStates]:
    """Move the person back wherever the resting hand would be within ``clearance_m`` of the board."""
    shift = np.clip(rest.wrist[:, 1] + clearance_m, 0.0, None)[:, None] * np.array([0.0, -1.0, 0.0])
    return replace(bodies, shoulder=bodies.shoulder + shift), replace(rest, wrist=rest.wrist + shift)
