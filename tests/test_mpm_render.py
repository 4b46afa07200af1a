"""Render on demand: splatted depth and per-particle colour through a pinhole camera."""
from __future__ import annotations

import numpy as np
import pytest

import mpm
import skills


def _scene():
    s = mpm.Scene(lower=(-0.06, -0.06, -0.025), upper=(0.06, 0.06, 0.05), dx=0.005)
    b = s.add_box(mpm.materials.Elastic(E=5e3, nu=0.3, density=1000), (-0.01, -0.01, 0.0), (0.01, 0.01, 0.02), color=(1.0, 0.0, 0.0))
    s.add_plate(skills.Plate(radius_m=0.04, rim_height_m=0.01))
    return s, b


def test_top_down_depth_and_colour():
    s, b = _scene()
    cam = mpm.Camera.look_at(eye=(0, 0, 0.3), target=(0, 0, 0), up=(0, 1, 0), width=64, height=64, fov_deg=30)
    rgb, depth = s.render(cam)
    assert rgb.shape == (64, 64, 3) and rgb.dtype == np.uint8 and depth.shape == (64, 64)
    c = depth[32, 32]
    top = s.positions(b)[:, 2].max()
    assert c == pytest.approx(0.3 - top, abs=0.004)  # within a splat radius of the top face
    assert tuple(rgb[32, 32]) == (255, 0, 0)
    # the plate's top plane is the background inside the rim, nothing outside it
    assert depth[32, 60] == 0.0 and tuple(rgb[32, 60]) == (0, 0, 0)  # 7 cm out: beyond the rim
    assert depth[32, 40] == pytest.approx(0.3, abs=1e-4)  # 2 cm out: the plate's surface
    # the block's footprint: 2 cm at 0.28 m through a 30 deg, 64 px camera ~ 9-10 px wide
    f = cam.fx
    width_px = (np.abs(depth[32] - c) < 0.005).sum()
    assert width_px == pytest.approx(f * 0.02 / (0.3 - top), abs=3)


def test_side_view_sees_the_nearest_face_and_colours_follow_particles():
    s, b = _scene()
    cols = np.tile([0.0, 0.0, 1.0], (s.n_particles, 1))
    cols[s.positions(b)[:, 0] > 0] = (0.0, 1.0, 0.0)  # +x half green
    s.set_colors(cols, b)
    cam = mpm.Camera.look_at(eye=(0.2, 0, 0.01), target=(0, 0, 0.01), up=(0, 0, 1), width=48, height=48, fov_deg=30)
    rgb, depth = s.render(cam)
    assert depth[24, 24] == pytest.approx(0.2 - 0.01, abs=0.004)
    assert tuple(rgb[24, 24]) == (0, 255, 0)  # the near (+x) half hides the far one


def test_the_index_buffer_names_the_particle_each_pixel_shows():
    from mpm.render import render_indexed

    s, b = _scene()
    x = s.positions(b)
    cols = np.tile([0.0, 0.0, 1.0], (s.n_particles, 1))
    cols[x[:, 0] > 0] = (0.0, 1.0, 0.0)
    s.set_colors(cols, b)
    cam = mpm.Camera.look_at(eye=(0.2, 0, 0.01), target=(0, 0, 0.01), up=(0, 0, 1), width=48, height=48, fov_deg=30)
    rgb, depth, index = render_indexed(s, cam)
    assert index.shape == depth.shape and index.dtype == np.int64
    seen = index >= 0
    assert seen.any()
    # every pixel that shows a particle has its colour, and that particle is the nearest there
    assert (rgb[seen] == (np.clip(cols[index[seen]], 0, 1) * 255 + 0.5).astype(np.uint8)).all()
    assert (x[index[seen], 0] > 0).mean() > 0.95  # the near (+x) half hides the far one
    u, v, z = cam.project(x[index[seen]])
    assert np.allclose(z, depth[seen], atol=1e-6)
    plate_px = ~seen & (depth > 0)
    assert plate_px.any() and (index[plate_px] == -1).all()
