"""Small rotation helpers (numpy only). Quaternions are (w, x, y, z), MuJoCo's order.

The utensil tip frame (``fork_tip`` in every robot model, after FLAIR's
``feeding_utensil.xacro``): +z runs along the tines and points out of their tips, +x runs
across the row of tines, +y is the normal of the fork's face (the side that carries food).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from . import fork


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix -> (4,) unit quaternion (w, x, y, z) with w >= 0."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def matrix_from_quat(q: np.ndarray) -> np.ndarray:
    """(4,) quaternion (w, x, y, z) -> (3, 3) rotation matrix."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (4,) quaternions (w, x, y, z)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Rotation angle between two unit quaternions, rad in [0, pi]."""
    d = abs(float(np.dot(a, b)) / float(np.linalg.norm(a) * np.linalg.norm(b)))
    return 2.0 * float(np.arccos(min(1.0, d)))


def tine_frame(tine_dir: ArrayLike, row_dir: ArrayLike) -> np.ndarray:
    """Tip orientation from where the tines point and where their row runs.

    Args:
        tine_dir: (3,) direction the tines point (tip frame +z), any length > 0.
        row_dir: (3,) direction across the row of tines (tip frame +x); its component along
            ``tine_dir`` is removed.
    Returns:
        (4,) quaternion (w, x, y, z) of the tip frame.
    """
    z = np.asarray(tine_dir, dtype=float)
    z = z / np.linalg.norm(z)
    x = np.asarray(row_dir, dtype=float)
    x = x - z * np.dot(x, z)
    n = np.linalg.norm(x)
    if n < 1e-9:
        raise ValueError(f"row_dir {row_dir!r} is parallel to tine_dir {tine_dir!r}")
    x = x / n
    y = np.cross(z, x)
    return quat_from_matrix(np.column_stack([x, y, z]))


def slerp(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Spherical interpolation between (4,) quaternions at fractions s (K,) -> (K, 4)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    s = np.atleast_1d(np.asarray(s, dtype=float))
    d = float(np.dot(a, b))
    if d < 0:
        b, d = -b, -d
    if d > 0.9995:
        out = a[None] + s[:, None] * (b - a)[None]
        return out / np.linalg.norm(out, axis=1, keepdims=True)
    th = np.arccos(d)
    return (np.sin((1 - s) * th)[:, None] * a + np.sin(s * th)[:, None] * b) / np.sin(th)


def rot_x(a: float) -> np.ndarray:
    """(3, 3) rotation about x by a rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(a: float) -> np.ndarray:
    """(3, 3) rotation about z by a rad."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def tip_quat(frame_quat: np.ndarray, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """Tip orientation for a utensil *frame* and joint angles.

    The utensil chain is base -> pitch -> roll -> tip. Expressed in tip-frame axes, the pitch
    joint turns about -x (FLAIR's pitch axis (0, -1, 0) of the fork base is the tip's -x) and the
    roll joint about +z (the tine axis). So with ``frame`` the tip orientation the utensil would
    have at pitch = roll = 0 for the current flange pose,

        R_tip = R_frame . Rx(-pitch) . Rz(roll).

    A positive pitch tilts the tines toward the frame's +y (the face normal) and turns the fork
    face upward when the tines start pointing down: the scooping motion.
    """
    R = matrix_from_quat(frame_quat) @ rot_x(-pitch_rad) @ rot_z(roll_rad)
    return quat_from_matrix(R)


#: The fork head as the clearance model sees it (the one geometry, :mod:`skills.fork`): the tines'
#: centre-line ends and radius, and the head bar's corners. The neck behind the head is left out:
#: it is never the lowest point of a plan's fork (FLAIR's rises behind the head).
TINE_RADIUS_M = fork.TINE_RADIUS_M
TINE_LENGTH_M = fork.TINE_LENGTH_M
#: Half the span of the tines' centre lines across the row, at its widest (the head bar), m.
TINE_ROW_HALF_SPAN_M = float(np.abs(fork.tine_centre_x(True)).max())
_HEAD_CORNERS = fork.head_bar().corners()
_TINE_ENDS = np.array([end for t in fork.tines() for end in (t.a_m, t.b_m)])
_Z_UP = np.array([0.0, 0.0, 1.0])
_Z_UP.flags.writeable = False  # a shared default argument


def fork_lowest_offset(quat: np.ndarray, up: np.ndarray = _Z_UP) -> float:
    """Height of the fork head's lowest point relative to the tip, m (<= 0), for a tip
    orientation ``quat`` in a z-up frame. A tip at height h puts the fork's lowest point at
    h + fork_lowest_offset(quat)."""
    R = matrix_from_quat(quat)
    zt = (_TINE_ENDS @ R.T) @ up - TINE_RADIUS_M
    zh = (_HEAD_CORNERS @ R.T) @ up
    return float(min(zt.min(), zh.min()))
