"""Rigid shapes (plate, fork) and the utensil kinematics that places the F/T sensor.

Numpy only; the engine evaluates the same shapes as signed distance fields on its grid.

Fork. The one fork geometry (:mod:`skills.fork`, the tip frame ``fork_tip``: +z along the tines
out of their tips, +x across the row of tines, +y the face normal), which MuJoCo's utensil and the
skills' clearance model use too: four capsule tines (30 mm, the row narrowing from 19 to 12 mm),
the head bar behind them and the neck. Each part is a box turned about the tip frame's y and
rounded by a radius: a box of half extents (r, r, l/2 + r) rounded by r is a capsule exactly.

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

from skills import Plate, fork


@dataclass(frozen=True)
class Box:
    """A box in the fork tip frame, turned about the tip frame's y and rounded.

    Attributes:
        center_m: centre (3,), m.
        half_m: half extents (3,) in the box's own axes, m (the rounding is inside them).
        angle_y_rad: turn about the tip frame's y, rad: the box's own z is (sin a, 0, cos a).
        radius_m: rounding radius, m (0: sharp corners; (r, r, l/2 + r) with r: a capsule).
    """

    center_m: tuple[float, float, float]
    half_m: tuple[float, float, float]
    angle_y_rad: float = 0.0
    radius_m: float = 0.0

    def _rot(self) -> np.ndarray:
        c, s = math.cos(self.angle_y_rad), math.sin(self.angle_y_rad)
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """Signed distance (M,) of tip-frame points p (M, 3), m (negative inside)."""
        p = np.atleast_2d(np.asarray(p, dtype=float))
        local = (p - np.array(self.center_m)) @ self._rot()  # rows: R^T (p - c)
        q = np.abs(local) - (np.array(self.half_m) - self.radius_m)
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0) - self.radius_m

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Tip-frame axis-aligned (lo (3,), hi (3,)) of the box, m."""
        ext = np.abs(self._rot()) @ np.array(self.half_m)
        c = np.array(self.center_m)
        return c - ext, c + ext

    @classmethod
    def capsule(cls, part: fork.Capsule) -> Box:
        """The box that is exactly the capsule ``part`` (its segment in the tip frame's x-z plane)."""
        a, b = np.array(part.a_m), np.array(part.b_m)
        d = b - a
        if abs(d[1]) > 1e-12:
            raise ValueError(f"capsule {part} leaves the x-z plane: a box turns about y only")
        r = part.radius_m
        mid = (a + b) / 2
        return cls((float(mid[0]), float(mid[1]), float(mid[2])), (r, r, float(np.linalg.norm(d)) / 2 + r),
                   float(math.atan2(d[0], d[2])), r)


@lru_cache(maxsize=1)
def _default_fork_boxes() -> tuple[Box, ...]:
    bar = fork.head_bar()
    return tuple(Box.capsule(t) for t in fork.tines()) + (Box(bar.center_m, bar.half_m), Box.capsule(fork.neck()))


def _default_blade_outline() -> tuple[tuple[float, float, float], ...]:
    bar = fork.head_bar()
    back = bar.center_m[2] - bar.half_m[2]
    w0, w1 = fork.ROW_WIDTH_ROOT_M / 2, fork.ROW_WIDTH_TIP_M / 2
    return ((back, -w0, w0), (-fork.TINE_LENGTH_M, -w0, w0), (0.0, -w1, w1))


@dataclass(frozen=True)
class ForkShape:
    """The fork as a union of boxes in the tip frame (at most 8 boxes).

    Attributes:
        boxes: the boxes (default: the one fork geometry, four tines, the head bar, the neck).
        n_blade: the first ``n_blade`` boxes form the blade sheet, the thin part that cuts (the
            tines and the head bar that joins them; their gaps are narrower than any grid
            cell, so the engine's side-aware transfers treat the row as one sheet).
        blade_outline: the sheet's outline in the tip frame's x-z plane, three stations from its
            back to its tip: (z, x_lo, x_hi) each, m, straight between them (the row narrows
            toward the tips). None: the one fork's outline with the default boxes, else the
            blade boxes' bounding rectangle.
    """

    boxes: tuple[Box, ...] = field(default_factory=_default_fork_boxes)
    n_blade: int = 5
    blade_outline: tuple[tuple[float, float, float], ...] | None = None

    def __post_init__(self):
        if self.blade_outline is not None:
            z = [st[0] for st in self.blade_outline]
            if len(z) != 3 or any(b < a for a, b in zip(z, z[1:], strict=False)) or any(lo > hi for _, lo, hi in self.blade_outline):
                raise ValueError(f"blade_outline {self.blade_outline!r}: three (z, x_lo, x_hi) stations, z rising, x_lo <= x_hi")

    def blade_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Tip-frame (lo (3,), hi (3,)) of the blade sheet, m."""
        k = max(1, min(self.n_blade, len(self.boxes)))
        b = [box.bounds() for box in self.boxes[:k]]
        return np.min([lo for lo, _ in b], axis=0), np.max([hi for _, hi in b], axis=0)

    def blade_stations(self) -> np.ndarray:
        """The sheet's outline (3, 3): rows (z, x_lo, x_hi) from its back to its tip, m."""
        if self.blade_outline is not None:
            return np.array(self.blade_outline, dtype=float)
        if self.boxes == _default_fork_boxes() and self.n_blade == 5:
            return np.array(_default_blade_outline(), dtype=float)
        lo, hi = self.blade_bounds()
        return np.array([[lo[2], lo[0], hi[0]], [0.5 * (lo[2] + hi[2]), lo[0], hi[0]], [hi[2], lo[0], hi[0]]])

    def over_blade(self, p: np.ndarray, tolerance_m: float = 0.0) -> np.ndarray:
        """Whether tip-frame points p (M, 3) lie over the sheet's outline (its x-z extent, grown
        by ``tolerance_m``), (M,) bool."""
        p = np.atleast_2d(np.asarray(p, dtype=float))
        st = self.blade_stations()
        x_lo = np.interp(p[:, 2], st[:, 0], st[:, 1]) - tolerance_m
        x_hi = np.interp(p[:, 2], st[:, 0], st[:, 2]) + tolerance_m
        return ((p[:, 2] >= st[0, 0] - tolerance_m) & (p[:, 2] <= st[-1, 0] + tolerance_m)
                & (p[:, 0] >= x_lo) & (p[:, 0] <= x_hi))

    def bounding_radius_m(self) -> float:
        """Radius of a sphere about the tip-frame origin that contains every box, m."""
        r = 0.0
        for b in self.boxes:
            lo, hi = b.bounds()
            r = max(r, float(np.linalg.norm(np.maximum(np.abs(lo), np.abs(hi)))))
        return r

    def sdf_local(self, p: np.ndarray) -> np.ndarray:
        """Signed distance (M,) of tip-frame points p (M, 3), m (negative inside)."""
        p = np.atleast_2d(np.asarray(p, dtype=float))
        d = np.full(p.shape[0], np.inf)
        for b in self.boxes:
            d = np.minimum(d, b.sdf(p))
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
