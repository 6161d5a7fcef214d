"""Two-segment arm: elbow placement from the swivel angle, segment frames, forward kinematics.

Segment frames: x along the segment (shoulder->elbow, elbow->wrist); z the elbow's hinge axis
(normal to the arm's plane); y = z x x. The upper arm's frame therefore carries the humeral
rotation (the hinge axis turns about the humerus with the swivel), and the forearm's frame is
further rotated about its own axis by the pronation/supination angle.
"""

from __future__ import annotations

import numpy as np

from imureach.sim.rotations import frame_from_axes, normalize


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def solve_elbow(
    shoulder: np.ndarray,
    wrist: np.ndarray,
    upper_arm_m: np.ndarray,
    forearm_m: np.ndarray,
    swivel_rad: np.ndarray,
    forward: np.ndarray,
    side: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Elbow position (..., 3, m) and hinge axis (..., 3, unit) for a shoulder and wrist.

    The elbow lies on the circle of points at ``upper_arm_m`` from the shoulder and
    ``forearm_m`` from the wrist; ``swivel_rad`` picks the point on it: 0 is the elbow
    hanging down-and-back (the natural low elbow), positive turns it outwards, away from the
    body on the arm's ``side`` (+1 right arm, -1 left arm). ``forward`` is the torso's
    horizontal forward direction (..., 3).
    """
    axis = wrist - shoulder
    distance = np.linalg.norm(axis, axis=-1)
    along = axis / distance[..., None]
    down_back = np.array([0.0, 0.0, -1.0]) - 0.5 * forward
    reference = normalize(down_back - _dot(down_back, along)[..., None] * along)
    lateral = np.cross(along, reference) * (-side)[..., None]
    direction = np.cos(swivel_rad)[..., None] * reference + np.sin(swivel_rad)[..., None] * lateral
    # law of cosines: distance from the shoulder to the circle's centre along the arm axis
    centre = (upper_arm_m**2 - forearm_m**2 + distance**2) / (2.0 * distance)
    radius = np.sqrt(np.clip(upper_arm_m**2 - centre**2, 0.0, None))
    elbow = shoulder + centre[..., None] * along + radius[..., None] * direction
    hinge = np.cross(along, direction)
    return elbow, hinge


def segment_frames(
    shoulder: np.ndarray,
    elbow: np.ndarray,
    wrist: np.ndarray,
    hinge: np.ndarray,
    pronation_rad: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(..., 3, 3) orientations of the upper arm and the forearm (segment to board frame)."""
    upper_x = normalize(elbow - shoulder)
    upper_z = normalize(hinge - _dot(hinge, upper_x)[..., None] * upper_x)
    upper = frame_from_axes(upper_x, np.cross(upper_z, upper_x), upper_z)
    fore_x = normalize(wrist - elbow)
    hinge_z = normalize(hinge - _dot(hinge, fore_x)[..., None] * fore_x)
    hinge_y = np.cross(hinge_z, fore_x)
    cos, sin = np.cos(pronation_rad)[..., None], np.sin(pronation_rad)[..., None]
    fore_y = cos * hinge_y + sin * hinge_z
    fore_z = np.cross(fore_x, fore_y)
    return upper, frame_from_axes(fore_x, fore_y, fore_z)


def forward_kinematics(
    shoulder: np.ndarray,
    upper: np.ndarray,
    fore: np.ndarray,
    upper_arm_m: np.ndarray,
    forearm_m: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Elbow and wrist positions (..., 3, m) from the shoulder and the segment orientations."""
    elbow = shoulder + upper[..., :, 0] * np.asarray(upper_arm_m)[..., None]
    wrist = elbow + fore[..., :, 0] * np.asarray(forearm_m)[..., None]
    return elbow, wrist


def soechting_flanders_angles(
    upper_direction: np.ndarray, fore_direction: np.ndarray, forward: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Elevation and yaw (rad) of the upper arm and forearm, Soechting & Flanders (1989).

    Upper-arm elevation is measured from the downward vertical, forearm elevation from the
    upward vertical; yaw about the vertical from ``forward`` (horizontal, unit) towards the right.
    Directions are (..., 3) unit vectors in a frame whose z is up.
    """
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(forward, up)
    theta_elv = np.arccos(np.clip(-_dot(upper_direction, up), -1.0, 1.0))
    theta_yaw = np.arctan2(_dot(upper_direction, right), _dot(upper_direction, forward))
    phi_elv = np.arccos(np.clip(_dot(fore_direction, up), -1.0, 1.0))
    phi_yaw = np.arctan2(_dot(fore_direction, right), _dot(fore_direction, forward))
    return theta_elv, theta_yaw, phi_elv, phi_yaw


def soechting_flanders_wrist(
    theta_elv: np.ndarray,
    theta_yaw: np.ndarray,
    phi_elv: np.ndarray,
    phi_yaw: np.ndarray,
    upper_arm_m: np.ndarray,
    forearm_m: np.ndarray,
    forward: np.ndarray,
) -> np.ndarray:
    """(..., 3) wrist position relative to the shoulder, m: the paper's eq. (1)-(3)."""
    l_u, l_f = np.asarray(upper_arm_m), np.asarray(forearm_m)
    p_x = l_u * np.sin(theta_elv) * np.sin(theta_yaw) + l_f * np.sin(phi_elv) * np.sin(phi_yaw)  # eq. (1)
    p_y = l_u * np.sin(theta_elv) * np.cos(theta_yaw) + l_f * np.sin(phi_elv) * np.cos(phi_yaw)  # eq. (2)
    p_z = -l_u * np.cos(theta_elv) + l_f * np.cos(phi_elv)  # eq. (3)
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(forward, up)
    return p_x[..., None] * right + p_y[..., None] * forward + p_z[..., None] * up
