"""Resting poses: the stable faces of the prism's hull and rigid placements on the ground.

A face of the convex hull of the end caps is a resting face when the centre of mass projects inside
it. The two ring (end) faces are excluded: standing on an end is a legal equilibrium, but not a pose
the robot rolls from. Placing the robot puts that face's outward normal straight down, the lateral
axis along world +y (so the forward direction, lateral x up, is world +x, yaw 0) and the lowest end
cap touching the ground.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import ConvexHull

END_FACE_COS = 0.9  # |normal . lateral| above this marks a ring (end) face


def lateral_axis(nodes: np.ndarray) -> np.ndarray:
    """Unit vector from the left polygon's centroid (even nodes) to the right one's (odd nodes)."""
    axis = nodes[1::2].mean(axis=0) - nodes[0::2].mean(axis=0)
    return axis / np.linalg.norm(axis)


def yaw_of(nodes: np.ndarray) -> float:
    """Heading of the forward direction (lateral x up) in the ground plane, rad in (-pi, pi]."""
    lat = lateral_axis(nodes)
    forward = np.array([lat[1], -lat[0]])
    return math.atan2(forward[1], forward[0])


def resting_faces(nodes: np.ndarray, margin: float = 1e-3) -> list[np.ndarray]:
    """Outward unit normals of the hull faces the robot can rest on, in a fixed order.

    Coplanar hull triangles are merged. The order is by node ids of the face, so it is the same on
    every machine. The normals are qhull's own plane equations (scipy): trimesh's hull (the same qhull)
    recomputes them by cross products, 1e-16 away, and the settled rest poses then move by ~1e-5 m
    in position and ~2e-5 in quaternion components, a physics change (measured on the committed v1
    3-bar's rest_1 and rest_3 keyframes).
    """
    hull = ConvexHull(nodes)
    com = nodes.mean(axis=0)
    faces: dict[tuple[int, ...], np.ndarray] = {}
    for eq in hull.equations:
        normal, offset = eq[:3], eq[3]
        on_plane = tuple(int(k) for k in np.flatnonzero(np.abs(nodes @ normal + offset) < 1e-9))
        if on_plane in faces or abs(normal @ lateral_axis(nodes)) > END_FACE_COS:
            continue
        # The CoM projects inside the face iff it is inside every edge of the face polygon.
        pts = nodes[list(on_plane)]
        proj = com - (com @ normal + offset) * normal
        if _inside_polygon(pts, normal, proj, margin):
            faces[on_plane] = normal
    return [faces[key] for key in sorted(faces)]


def _inside_polygon(pts: np.ndarray, normal: np.ndarray, point: np.ndarray, margin: float) -> bool:
    centre = pts.mean(axis=0)
    u = pts[0] - centre
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    flat = np.stack([(pts - centre) @ u, (pts - centre) @ v], axis=1)
    order = np.argsort(np.arctan2(flat[:, 1], flat[:, 0]))
    poly = flat[order]
    q = np.array([(point - centre) @ u, (point - centre) @ v])
    for k in range(len(poly)):
        a, b = poly[k], poly[(k + 1) % len(poly)]
        edge = b - a
        cross = edge[0] * (q[1] - a[1]) - edge[1] * (q[0] - a[0])
        if cross / np.linalg.norm(edge) < margin:
            return False
    return True


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation matrix taking unit vector a onto unit vector b."""
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1 + 1e-12:  # opposite: turn half a revolution about any axis normal to a
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def yaw_matrix(yaw: float) -> np.ndarray:
    """Rotation about world z by ``yaw`` rad."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def place_on_face(nodes: np.ndarray, normal: np.ndarray, cap_radius: float) -> np.ndarray:
    """End-cap positions with ``normal`` pointing down, yaw 0, CoM over the origin, caps on z = 0."""
    down = rotation_between(normal, np.array([0.0, 0.0, -1.0]))
    placed = (nodes - nodes.mean(axis=0)) @ down.T
    placed = placed @ yaw_matrix(-yaw_of(placed)).T
    placed[:, 2] += cap_radius - placed[:, 2].min()
    return placed


def rotation_to_quat(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix."""
    w = math.sqrt(max(0.0, 1 + rot[0, 0] + rot[1, 1] + rot[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1 + rot[0, 0] - rot[1, 1] - rot[2, 2])) / 2, rot[2, 1] - rot[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1 - rot[0, 0] + rot[1, 1] - rot[2, 2])) / 2, rot[0, 2] - rot[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1 - rot[0, 0] - rot[1, 1] + rot[2, 2])) / 2, rot[1, 0] - rot[0, 1])
    q = np.array([w, x, y, z])
    return q / np.linalg.norm(q)


def rod_frames(nodes: np.ndarray, bars: int) -> tuple[np.ndarray, np.ndarray]:
    """Body position (rod midpoint) and quaternion (local z from node 2i to 2i+1) of every rod."""
    pos = np.zeros((bars, 3))
    quat = np.zeros((bars, 4))
    z = np.array([0.0, 0.0, 1.0])
    for i in range(bars):
        a, b = nodes[2 * i], nodes[2 * i + 1]
        pos[i] = (a + b) / 2
        quat[i] = rotation_to_quat(rotation_between(z, (b - a) / np.linalg.norm(b - a)))
    return pos, quat
