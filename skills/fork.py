"""The fork on the 2-DoF utensil: one geometry, in the utensil tip frame, for every model of it.

MuJoCo's utensil (``robots.model`` adds the tine, head-bar and neck geoms from here), the MPM
fork (``mpm.geometry.ForkShape``'s default boxes) and the skills' clearance model
(:func:`skills.geometry.fork_lowest_offset`) all read these numbers; ``tests/test_fork_geometry.py``
checks that the three agree.

Tip frame (``fork_tip``, :mod:`skills.geometry`): +z along the tines and out of their tips, +x
across the row of tines, +y the face normal. The tips are at z = 0.

Where the numbers come from. FLAIR's fork (``roll_link.stl`` of ``feeding_utensil.xacro``, as
read for issue 21): four tines about 30 mm long, their row narrowing from 19 mm across at the
head to 12 mm across at the tips; the head 19 mm wide (the mesh's AABB, +-9.47 mm,
kinematics.md section 5); the fork reaches 98.5 mm back from the tips (fork_tip.stl's AABB). The
tine cross-section (a 1.2 mm radius) and the head bar's and neck's sizes are ours, sized to the
mesh extents. Not modelled (provisional): the bow of FLAIR's tines and head out of the face
plane (the mesh's AABB spans -12.1 to +17.6 mm along the face normal, but no profile of the bow is
in any source here): the tines here are straight, in the face plane.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Number of tines.
TINE_COUNT = 4
#: Tine length from the head bar to the tips, m (FLAIR's ~30 mm).
TINE_LENGTH_M = 0.030
#: Tine radius, m (the tines are capsules: a round rod with a round end).
TINE_RADIUS_M = 0.0012
#: Width of the row of tines, outer edge to outer edge, at the head bar and at the tips, m.
ROW_WIDTH_ROOT_M = 0.019
ROW_WIDTH_TIP_M = 0.012
#: The head bar that joins the tines: a box behind the tine roots, half extents (x, y, z), m.
HEAD_BAR_HALF_M = (ROW_WIDTH_ROOT_M / 2, 0.0015, 0.003)
#: The blade that cuts when the fork is on its side: the tines and the head bar behind them, m.
BLADE_LENGTH_M = TINE_LENGTH_M + 2 * HEAD_BAR_HALF_M[2]
#: The neck (a capsule on the tine axis from the head bar back toward the roll hub), its radius
#: and its ends' z, m.
NECK_RADIUS_M = 0.004
NECK_Z_M = (-0.075, -(TINE_LENGTH_M + HEAD_BAR_HALF_M[2]))
#: How far the fork reaches back from the tips, m (fork_tip.stl's AABB).
FORK_DEPTH_M = 0.0985


@dataclass(frozen=True, slots=True)
class Capsule:
    """A segment ``a_m`` -> ``b_m`` (each (3,), tip frame, m) grown by ``radius_m``."""

    a_m: tuple[float, float, float]
    b_m: tuple[float, float, float]
    radius_m: float

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """Signed distance (M,) of tip-frame points p (M, 3), m (negative inside)."""
        p = np.atleast_2d(np.asarray(p, dtype=float))
        a, b = np.array(self.a_m), np.array(self.b_m)
        ab = b - a
        t = np.clip((p - a) @ ab / float(ab @ ab), 0.0, 1.0)
        return np.linalg.norm(p - (a + t[:, None] * ab), axis=1) - self.radius_m


@dataclass(frozen=True, slots=True)
class HeadBar:
    """The axis-aligned box behind the tines: centre (3,) and half extents (3,), tip frame, m."""

    center_m: tuple[float, float, float]
    half_m: tuple[float, float, float]

    def corners(self) -> np.ndarray:
        """The eight corners (8, 3), m."""
        c, h = np.array(self.center_m), np.array(self.half_m)
        return np.array([c + h * [sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """Signed distance (M,) of tip-frame points p (M, 3), m (negative inside)."""
        q = np.abs(np.atleast_2d(np.asarray(p, dtype=float)) - np.array(self.center_m)) - np.array(self.half_m)
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def tine_centre_x(root: bool) -> np.ndarray:
    """The tines' centre lines across the row (TINE_COUNT,), m, at the head bar or at the tips."""
    width = ROW_WIDTH_ROOT_M if root else ROW_WIDTH_TIP_M
    spacing = (width - 2 * TINE_RADIUS_M) / (TINE_COUNT - 1)
    return (np.arange(TINE_COUNT) - (TINE_COUNT - 1) / 2) * spacing


def tines() -> tuple[Capsule, ...]:
    """The tines, root to tip: each a capsule whose round end reaches z = 0."""
    roots, tips = tine_centre_x(True), tine_centre_x(False)
    return tuple(Capsule((float(x0), 0.0, -TINE_LENGTH_M), (float(x1), 0.0, -TINE_RADIUS_M), TINE_RADIUS_M)
                 for x0, x1 in zip(roots, tips, strict=True))


def head_bar() -> HeadBar:
    """The head bar, from the tine roots 2 x HEAD_BAR_HALF_M[2] back."""
    return HeadBar((0.0, 0.0, -(TINE_LENGTH_M + HEAD_BAR_HALF_M[2])), HEAD_BAR_HALF_M)


def neck() -> Capsule:
    """The neck on the tine axis, from the roll hub to the head bar's centre."""
    return Capsule((0.0, 0.0, NECK_Z_M[0]), (0.0, 0.0, NECK_Z_M[1]), NECK_RADIUS_M)


def head_sdf(p: np.ndarray) -> np.ndarray:
    """Signed distance (M,) of tip-frame points p (M, 3) from the head (tines and head bar), m."""
    d = head_bar().sdf(p)
    for t in tines():
        d = np.minimum(d, t.sdf(p))
    return d
