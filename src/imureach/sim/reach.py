"""The reaching movement: a closed-form function of time for every episode.

The hand follows a minimum-jerk profile (Flash & Hogan 1985) from its rest pose to the target,
bowed sideways, optionally ending in a short corrective sub-movement that superimposes on the
primary one (the classic two-component reach); the shoulder moves with the trunk; tremor and
postural sway continue throughout. Being closed-form, the plan can be evaluated at any time,
so velocities and accelerations come from exact central differences, not from resampling.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from imureach.sim.arm import segment_frames, solve_elbow
from imureach.sim.body import Bodies, RestStates
from imureach.sim.config import MotionConfig
from imureach.sim.rotations import normalize


def minimum_jerk(phase: np.ndarray) -> np.ndarray:
    """Position profile 0 -> 1 of a minimum-jerk movement, phase clipped to [0, 1]."""
    tau = np.clip(phase, 0.0, 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)


@dataclass(frozen=True)
class ReachPlan:
    """All parameters of every episode's motion; (E, ...) arrays. Positions in m, board frame."""

    upper_arm_m: np.ndarray
    forearm_m: np.ndarray
    side: np.ndarray  # +1 right arm, -1 left arm
    forward: np.ndarray  # (E, 3) torso forward
    shoulder_rest: np.ndarray  # (E, 3)
    trunk_shift: np.ndarray  # (E, 3) shoulder displacement over the reach
    trunk_onset_s: np.ndarray
    trunk_duration_s: np.ndarray
    wrist_start: np.ndarray  # (E, 3)
    primary_aim: np.ndarray  # (E, 3) end point of the primary movement
    target: np.ndarray  # (E, 3) intended final wrist position
    bow: np.ndarray  # (E, 3) peak sideways deviation of the path
    onset_s: np.ndarray
    primary_duration_s: np.ndarray
    corrective_start_s: np.ndarray
    corrective_duration_s: np.ndarray
    swivel_start_rad: np.ndarray
    swivel_end_rad: np.ndarray
    pronation_start_rad: np.ndarray
    pronation_end_rad: np.ndarray
    tremor_hz: np.ndarray  # (E, 2)
    tremor_amplitude: np.ndarray  # (E, 2, 3) m
    tremor_phase: np.ndarray  # (E, 2)
    sway_hz: np.ndarray  # (E,)
    sway_amplitude: np.ndarray  # (E, 3) m
    sway_phase: np.ndarray  # (E, 3)

    @property
    def motion_end_s(self) -> np.ndarray:
        return np.maximum(self.onset_s + self.primary_duration_s, self.corrective_start_s + self.corrective_duration_s)

    def with_changes(self, **changes: np.ndarray) -> "ReachPlan":
        return replace(self, **changes)


def _col(values: np.ndarray) -> np.ndarray:
    """(E,) -> (E, 1) so per-episode values broadcast over (E, K) times."""
    return np.asarray(values)[:, None]


def _phases(plan: ReachPlan, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    primary = minimum_jerk((t - _col(plan.onset_s)) / _col(plan.primary_duration_s))
    corrective = minimum_jerk((t - _col(plan.corrective_start_s)) / _col(plan.corrective_duration_s))
    return primary, corrective


def postural_sway(plan: ReachPlan, t: np.ndarray) -> np.ndarray:
    """(E, K, 3) m: the whole body's sway at times t (E, K), s, as it moves the arm."""
    angle = 2 * np.pi * _col(plan.sway_hz)[..., None] * t[..., None] + plan.sway_phase[:, None, :]
    return plan.sway_amplitude[:, None, :] * np.sin(angle)


def trunk_lean(plan: ReachPlan, t: np.ndarray) -> np.ndarray:
    """(E, K) 0 -> 1: how far the trunk's shift of the shoulder has gone at times t (E, K), s."""
    return minimum_jerk((t - _col(plan.trunk_onset_s)) / _col(plan.trunk_duration_s))


def shoulder_path(plan: ReachPlan, t: np.ndarray, sway: bool = True) -> np.ndarray:
    """(E, K, 3) shoulder position at times t (E, K), s."""
    lean = trunk_lean(plan, t)
    path = plan.shoulder_rest[:, None, :] + lean[..., None] * plan.trunk_shift[:, None, :]
    return path + postural_sway(plan, t) if sway else path


def wrist_path(plan: ReachPlan, t: np.ndarray, tremor: bool = True) -> np.ndarray:
    """(E, K, 3) wrist position at times t (E, K), s."""
    primary, corrective = _phases(plan, t)
    start, aim = plan.wrist_start[:, None, :], plan.primary_aim[:, None, :]
    path = (
        start
        + primary[..., None] * (aim - start)
        + (4.0 * primary * (1.0 - primary))[..., None] * plan.bow[:, None, :]
        + corrective[..., None] * (plan.target - plan.primary_aim)[:, None, :]
    )
    if not tremor:
        return path
    angle = 2 * np.pi * plan.tremor_hz[:, None, :] * t[..., None] + plan.tremor_phase[:, None, :]
    shake = np.einsum("ekc,ecd->ekd", np.sin(angle), plan.tremor_amplitude)
    return path + shake + postural_sway(plan, t)


@dataclass(frozen=True)
class ArmState:
    """Arm at times t: joint positions (E, K, 3) m and segment orientations (E, K, 3, 3)."""

    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    upper: np.ndarray
    fore: np.ndarray


def arm_state(plan: ReachPlan, t: np.ndarray) -> ArmState:
    shoulder, wrist = shoulder_path(plan, t), wrist_path(plan, t)
    primary, _ = _phases(plan, t)
    swivel = _col(plan.swivel_start_rad) + primary * _col(plan.swivel_end_rad - plan.swivel_start_rad)
    pronation = _col(plan.pronation_start_rad) + primary * _col(plan.pronation_end_rad - plan.pronation_start_rad)
    forward = np.broadcast_to(plan.forward[:, None, :], shoulder.shape)
    elbow, hinge = solve_elbow(
        shoulder, wrist, _col(plan.upper_arm_m), _col(plan.forearm_m), swivel, forward, _col(plan.side)
    )
    upper, fore = segment_frames(shoulder, elbow, wrist, hinge, pronation)
    return ArmState(shoulder, elbow, wrist, upper, fore)


def sample_plan(
    bodies: Bodies,
    rest: RestStates,
    target: np.ndarray,
    upper_arm_m: np.ndarray,
    forearm_m: np.ndarray,
    side: np.ndarray,
    episode_s: float,
    config: MotionConfig,
    rng: np.random.Generator,
) -> ReachPlan:
    """Draw each episode's motion towards ``target`` (E, 3), m, from the rest state."""
    n = len(target)
    arm = upper_arm_m + forearm_m
    distance = np.linalg.norm(target - rest.wrist, axis=1)
    total = np.clip(
        config.duration_base_s + config.duration_per_m_s * distance + rng.normal(0, config.duration_jitter_s, n),
        *config.duration_s,
    )
    latest_onset = np.minimum(config.onset_s[1], episode_s - config.min_hold_s - total)
    onset = rng.uniform(config.onset_s[0], np.maximum(latest_onset, config.onset_s[0]))
    corrective = rng.random(n) < config.p_corrective
    corrective_duration = rng.uniform(*config.corrective_duration_s, n)
    corrective_start = onset + total - corrective_duration  # without a correction its amplitude is zero
    primary_duration = np.where(
        corrective, corrective_start + rng.uniform(0.3, 0.7, n) * corrective_duration - onset, total
    )
    error = rng.normal(0.0, config.corrective_error_m, (n, 3)) * np.array([1.0, 0.5, 1.0])
    error[:, 1] = -np.abs(error[:, 1])  # the primary movement may stop short of the board, not go through it
    primary_aim = target + np.where(corrective[:, None], error, 0.0)
    bow = _sample_bow(rest.wrist, target, bodies, config, rng)
    to_target = normalize(target - bodies.shoulder)
    reach_excess = np.clip(np.linalg.norm(target - bodies.shoulder, axis=1) - config.comfortable_reach * arm, 0, None)
    trunk = to_target * (reach_excess + rng.uniform(*config.trunk_shift_m, n))[:, None] + rng.normal(0, 0.01, (n, 3))
    tremor_amplitude = rng.uniform(*config.tremor_amplitude_m, (n, 2, 1)) * normalize(rng.normal(0, 1, (n, 2, 3)))
    plan = ReachPlan(
        upper_arm_m=upper_arm_m,
        forearm_m=forearm_m,
        side=side,
        forward=bodies.forward,
        shoulder_rest=bodies.shoulder,
        trunk_shift=trunk,
        trunk_onset_s=onset - rng.uniform(0.0, 0.05, n),
        trunk_duration_s=0.9 * total,
        wrist_start=rest.wrist,
        primary_aim=primary_aim,
        target=target,
        bow=bow,
        onset_s=onset,
        primary_duration_s=primary_duration,
        corrective_start_s=corrective_start,
        corrective_duration_s=corrective_duration,
        swivel_start_rad=rest.swivel_rad,
        swivel_end_rad=np.deg2rad(rng.normal(*config.swivel_target_deg, n)),
        pronation_start_rad=rest.pronation_rad,
        pronation_end_rad=np.deg2rad(rng.normal(*config.pronation_target_deg, n)),
        tremor_hz=rng.uniform(8.0, 12.0, (n, 2)),
        tremor_amplitude=tremor_amplitude,
        tremor_phase=rng.uniform(0, 2 * np.pi, (n, 2)),
        sway_hz=rng.uniform(0.2, 0.6, n),
        sway_amplitude=rng.uniform(*config.sway_amplitude_m, (n, 1)) * normalize(rng.normal(0, 1, (n, 3))),
        sway_phase=rng.uniform(0, 2 * np.pi, (n, 3)),
    )
    return keep_feasible(plan, episode_s)


def _sample_bow(
    start: np.ndarray, target: np.ndarray, bodies: Bodies, config: MotionConfig, rng: np.random.Generator
) -> np.ndarray:
    """(E, 3) m: sideways bow of the hand path, curving outwards, up and in front of the body."""
    n = len(target)
    path = target - start
    length = np.linalg.norm(path, axis=1)
    direction = rng.normal(0.0, 1.0, (n, 3)) + 0.5 * bodies.outward + np.array([0.0, 0.0, 0.5]) + bodies.forward
    direction = _perpendicular(direction, path)
    direction[:, 1] = np.minimum(direction[:, 1], 0.0)  # never bow through the board
    return direction * (rng.uniform(*config.bow_fraction, n) * length)[:, None]


def _perpendicular(direction: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Unit part of (E, 3) ``direction`` perpendicular to (E, 3) ``path``."""
    along = normalize(path)
    return normalize(direction - np.sum(direction * along, 1, keepdims=True) * along)


# Anatomical limits on the shoulder-to-wrist distance, as fractions of l_u + l_f.
MAX_REACH = 0.96
MIN_REACH = 0.30


def keep_feasible(plan: ReachPlan, episode_s: float, iterations: int = 10) -> ReachPlan:
    """Reshape plans whose hand path leaves the arm's reach.

    Too far: the trunk leans further towards the target. Too close (the hand would pass
    through the shoulder): the path bows further away from the shoulder.
    """
    t = np.broadcast_to(np.linspace(0.0, episode_s, 121), (len(plan.onset_s), 121))
    arm = (plan.upper_arm_m + plan.forearm_m)[:, None]
    for _ in range(iterations):
        wrist, shoulder = wrist_path(plan, t, tremor=False), shoulder_path(plan, t, sway=False)
        distance = np.linalg.norm(wrist - shoulder, axis=2)
        too_far = np.clip(distance.max(axis=1) - (MAX_REACH - 0.01) * arm[:, 0], 0.0, None)
        too_close = np.clip((MIN_REACH + 0.02) * arm[:, 0] - distance.min(axis=1), 0.0, None)
        if not too_far.any() and not too_close.any():
            break
        # the hand goes round the front of the body, as people do
        away = _perpendicular(plan.forward + np.array([0.0, 0.0, 0.2]), plan.target - plan.wrist_start)
        plan = plan.with_changes(
            trunk_shift=plan.trunk_shift + 1.2 * too_far[:, None] * normalize(plan.target - plan.shoulder_rest),
            bow=plan.bow + 1.5 * too_close[:, None] * away,
        )
    return plan
