"""Rigid shapes (plate, fork) and the utensil kinematics that places the F/T sensor.

Numpy only; the engine evaluates the same shapes as signed distance fields on its grid.

Fork. In the utensil tip frame ``fork_tip`` (skills.geometry: +z along the tines out of their
tips, +x across the row of tines, +y the face normal) the fork occupies z in [-0.0985, 0]
(FLAIR's fork_tip.stl AABB, kinematics.md section 5), 19 mm wide across x. We model it as
boxes: four tines, the root bar that joins them, and the neck.

Sensor. The ATI Nano25 sits between the arm and the utensil base (paper, "Hardware"), i.e. at
the ``forkbase`` frame of FLAIR's feeding_utensil.xacro. The chain forkbase -> fork_tip is
Tx(0.0395) Ry(-pitch) Tx(0.045083) Rx(roll) Tx(0.095) Rrpy(pi/2, 0, pi/2); the sensor pose is
the tip pose times the inverse of that chain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from skills import Plate


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the fork tip frame: centre (3,) and half extents (3,), m."""

    center_m: tuple[float, float, float]
    half_m: tuple[float, float, float]


def _default_fork_boxes() -> tuple[Box, ...]:
    tine_len, tine_w, thick = 0.040, 0.003, 0.002
    width = 0.019
    pitch = (width - tine_w) / 3  # centre-to-centre spacing of the four tines
    tines = tuple(
        Box((-1.5 * pitch + i * pitch, 0.0, -tine_len / 2), (tine_w / 2, thick / 2, tine_len / 2))
        for i in range(4)
    )
    root = Box((0.0, 0.0, -tine_len - 0.005), (width / 2, thick / 2, 0.005))
    neck_len = 0.0985 - tine_len - 0.010
    neck = Box((0.0, 0.0, -tine_len - 0.010 - neck_len / 2), (0.004, 0.0015, neck_len / 2))
    return tines + (root, neck)


@dataclass(frozen=True)
class ForkShape:
    """The fork as a union of boxes in the tip frame (at most 8 boxes).

    Attributes:
        boxes: the boxes (default: FLAIR's fork, four tines, the root bar, the neck).
        n_blade: the first ``n_blade`` boxes form the blade sheet, the thin part that cuts (the
            tines and the root bar that joins them; their gaps are narrower than any grid
            cell, so the engine's side-aware transfers treat the row as one sheet).
    """

    boxes: tuple[Box, ...] = field(default_factory=_default_fork_boxes)
    n_blade: int = 5

    def blade_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Tip-frame (lo (3,), hi (3,)) of the blade sheet, m."""
        k = max(1, min(self.n_blade, len(self.boxes)))
        c = np.array([b.center_m for b in self.boxes[:k]])
        h = np.array([b.half_m for b in self.boxes[:k]])
        return (c - h).min(axis=0), (c + h).max(axis=0)

    def bounding_radius_m(self) -> float:
        """Radius of a sphere about the tip-frame origin that contains every box, m."""
        r = 0.0
        for b in self.boxes:
            c, h = np.abs(np.array(b.center_m)), np.array(b.half_m)
            r = max(r, float(np.linalg.norm(c + h)))
        return r

    def sdf_local(self, p: np.ndarray) -> np.ndarray:
        """Signed distance (M,) of tip-frame points p (M, 3), m (negative inside)."""
        p = np.atleast_2d(np.asarray(p, dtype=float))
        d = np.full(p.shape[0], np.inf)
        for b in self.boxes:
            q = np.abs(p - np.array(b.center_m)) - np.array(b.half_m)
            out = np.linalg.norm(np.maximum(q, 0), axis=1)
            inside = np.minimum(q.max(axis=1), 0)
            d = np.minimum(d, out + inside)
        return d


@dataclass(frozen=True)
class PlateShape:
    """A shallow dish: a flat disc with a rim, revolved about the plate-frame z axis.

    The plate frame's origin is the centre of the flat top surface. The solid is the union of
    the base slab (r <= radius + rim_width, -thickness <= z <= 0) and the rim ring
    (radius <= r <= radius + rim_width, -thickness <= z <= rim_height).

    Attributes:
        plate: the skills.Plate (radius_m, rim_height_m); its base-frame pose is not used.
        rim_width_m: radial thickness of the rim wall, m.
        thickness_m: thickness of the base slab, m.
        center_m: where the plate-frame origin sits in the scene, m.
    """

    plate: Plate
    rim_width_m: float = 0.008
    thickness_m: float = 0.004
    center_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def sdf(self, x: np.ndarray) -> np.ndarray:
        """Signed distance (M,) of scene points x (M, 3), m."""
        x = np.atleast_2d(np.asarray(x, dtype=float)) - np.array(self.center_m)
        r = np.hypot(x[:, 0], x[:, 1])
        z = x[:, 2]
        R, w, h, t = self.plate.radius_m, self.rim_width_m, self.plate.rim_height_m, self.thickness_m

        def box2(cr, cz, hr, hz):
            qr, qz = np.abs(r - cr) - hr, np.abs(z - cz) - hz
            return np.hypot(np.maximum(qr, 0), np.maximum(qz, 0)) + np.minimum(np.maximum(qr, qz), 0)

        slab = box2(0.0, -t / 2, R + w, t / 2)
        rim = box2(R + w / 2, (h - t) / 2, w / 2, (h + t) / 2)
        return np.minimum(slab, rim)


# -- utensil kinematics ------------------------------------------------------------------
#: forkbase -> pitch joint, pitch -> roll joint, roll -> tip offsets along x, m (U.xacro)
PITCH_OFFSET_M = 0.0395
ROLL_OFFSET_M = 0.045083
TIP_OFFSET_M = 0.095


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=float)


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=float)


def _T(R: np.ndarray | None = None, t: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = t
    return T


def forkbase_to_tip(pitch_rad: float, roll_rad: float) -> np.ndarray:
    """(4, 4) pose of ``fork_tip`` in ``forkbase`` for the utensil joint angles, m."""
    return (
        _T(t=(PITCH_OFFSET_M, 0, 0))
        @ _T(_ry(-pitch_rad))  # pitch axis is (0, -1, 0)
        @ _T(t=(ROLL_OFFSET_M, 0, 0))
        @ _T(_rx(roll_rad))
        @ _T(t=(TIP_OFFSET_M, 0, 0))
        @ _T(_rz(math.pi / 2) @ _rx(math.pi / 2))  # URDF rpy (pi/2, 0, pi/2) = Rz Ry Rx
    )


@lru_cache(maxsize=256)
def _tip_to_forkbase(pitch_rad: float, roll_rad: float) -> np.ndarray:
    # plans hold the joints constant over long stretches: cache the inverse chain
    return np.linalg.inv(forkbase_to_tip(pitch_rad, roll_rad))


def sensor_pose(tip_pos_m: np.ndarray, tip_R: np.ndarray, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """(4, 4) pose of the F/T sensor (``forkbase``) from the tip pose and the joint angles."""
    return _T(np.asarray(tip_R, float), tuple(np.asarray(tip_pos_m, float))) @ _tip_to_forkbase(
        float(pitch_rad), float(roll_rad)
    )


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) (axis x angle, rad) of a rotation matrix R (3, 3)."""
    c = max(-1.0, min(1.0, (np.trace(R) - 1) / 2))
    a = math.acos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if a < 1e-7:
        return 0.5 * w
    if math.pi - a < 1e-5:  # near pi: axis from the symmetric part
        axis = np.sqrt(np.maximum((np.diag(R) + 1) / 2, 0))
        i = int(np.argmax(axis))
        axis = (R[:, i] + np.eye(3)[:, i]) / np.linalg.norm(R[:, i] + np.eye(3)[:, i])
        return axis * a
    return w * (a / (2 * math.sin(a)))
