"""Rigid shapes: the fork's boxes and the plate's revolved profile as signed distances."""
from __future__ import annotations

import numpy as np
import pytest

import skills
from mpm.geometry import Box, ForkShape, PlateShape, rotation_log


def test_fork_matches_flairs_utensil_extents():
    """FLAIR's fork: 19 mm across the head, 30 mm tines whose row narrows to 12 mm at the tips."""
    f = ForkShape()
    d = f.sdf_local(np.array([[-0.0095, 0, -0.033], [0.0016, 0, 0.0], [-0.006, 0, -0.0012], [0.0, 0, -0.02],
                              [-0.004, 0.01, -0.02], [0, 0, -0.07], [0.0, 0, 0.001]]))
    assert d[:3] == pytest.approx([0.0, 0.0, 0.0], abs=5e-5)  # the bar's edge, an inner tip, an outer tip's edge
    assert 0 < d[3] < 0.002 and d[4] == pytest.approx(0.0088, abs=2e-4) and d[5] < 0  # gap, face, neck
    assert d[6] > 0.0009  # nothing beyond the tips
    lo, hi = f.blade_bounds()
    assert hi[0] - lo[0] == pytest.approx(0.019, abs=3e-4) and lo[2] == pytest.approx(-0.036)
    over = f.over_blade(np.array([[0.009, 0, -0.031], [0.009, 0, -0.002], [0.0055, 0, -0.002]]))
    assert over.tolist() == [True, False, True]  # the sheet narrows toward the tips
    # a fork of one's own boxes, with no outline given: the blade boxes' bounding rectangle
    own = ForkShape(boxes=(Box((0.0, 0.0, -0.02), (0.009, 0.001, 0.02)),), n_blade=1)
    assert own.blade_stations()[:, 1:].tolist() == [[-0.009, 0.009]] * 3
    assert own.over_blade(np.array([[0.0085, 0, -0.002]])).tolist() == [True]


def test_plate_is_a_dish_with_a_rim():
    p = PlateShape(skills.Plate(radius_m=0.1, rim_height_m=0.02), rim_width_m=0.008, thickness_m=0.004, center_m=(0, 0, 0.01))
    pts = np.array([[0, 0, 0.015], [0, 0, 0.008], [0.104, 0, 0.025], [0.104, 0, 0.035], [0.09, 0, 0.02]])
    d = p.sdf(pts)
    assert d[0] == pytest.approx(0.005)  # 5 mm above the eating surface
    assert d[1] == pytest.approx(-0.002)  # inside the base slab
    assert d[2] < 0  # inside the rim wall
    assert d[3] == pytest.approx(0.005)  # above the rim top
    assert d[4] == pytest.approx(0.01)  # 1 cm from the rim's inner face


def test_rotation_log_inverts_axis_angle():
    from skills.geometry import matrix_from_quat

    for axis, ang in (((0, 0, 1), 0.3), ((1, 1, 0), 2.0), ((0, 1, 0), np.pi - 1e-7)):
        a = np.array(axis, float) / np.linalg.norm(axis)
        q = np.r_[np.cos(ang / 2), np.sin(ang / 2) * a]
        assert np.allclose(rotation_log(matrix_from_quat(q)), a * ang, atol=1e-5)
