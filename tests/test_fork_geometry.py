"""One fork everywhere (issue 21): MuJoCo's utensil geoms as compiled, the MPM fork (its numpy
SDF and the engine's), and the skills' clearance model agree within 0.5 mm."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

import robots
from mpm.geometry import ForkShape
from skills import fork
from skills.geometry import fork_lowest_offset, matrix_from_quat

TOL_M = 0.0005
HEAD = tuple(f"tine_{i}" for i in range(fork.TINE_COUNT)) + ("utensil_head_col",)
PARTS = HEAD + ("utensil_neck_col",)


@pytest.fixture(scope="module")
def mj_parts():
    """Each fork geom of a compiled robot model in the tip frame: (name, type, size, pos (3,), R (3, 3))."""
    robot = robots.load("franka_panda")
    m, d = robot.model, mujoco.MjData(robot.model)
    d.qpos[:] = m.key("home").qpos
    mujoco.mj_forward(m, d)
    tip = m.site("fork_tip").id
    p_t, R_t = d.site_xpos[tip].copy(), d.site_xmat[tip].reshape(3, 3).copy()
    out = []
    for name in PARTS:
        g = m.geom(name).id
        out.append((name, int(m.geom_type[g]), m.geom_size[g].copy(), R_t.T @ (d.geom_xpos[g] - p_t),
                    R_t.T @ d.geom_xmat[g].reshape(3, 3)))
    return out


def _mj_sdf(parts, p: np.ndarray) -> np.ndarray:
    d = np.full(len(p), np.inf)
    for _, typ, size, pos, R in parts:
        local = (p - pos) @ R
        if typ == mujoco.mjtGeom.mjGEOM_CAPSULE:
            z = np.clip(local[:, 2], -size[1], size[1])
            dist = np.linalg.norm(local - np.c_[np.zeros((len(p), 2)), z], axis=1) - size[0]
        else:
            assert typ == mujoco.mjtGeom.mjGEOM_BOX
            q = np.abs(local) - size
            dist = np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
        d = np.minimum(d, dist)
    return d


def _near_surface_points(n: int = 40000) -> np.ndarray:
    rng = np.random.default_rng(7)
    p = rng.uniform([-0.012, -0.006, -0.085], [0.012, 0.006, 0.003], (n, 3))
    return p[np.abs(ForkShape().sdf_local(p)) < 0.004]


def test_the_mujoco_geoms_are_the_one_fork(mj_parts):
    """MuJoCo's tines, head bar and neck, read back from the compiled model, against the MPM
    fork's signed distance near the surface (where a clearance or a contact is decided)."""
    p = _near_surface_points()
    assert len(p) > 5000
    err = np.abs(_mj_sdf(mj_parts, p) - ForkShape().sdf_local(p))
    assert err.max() <= TOL_M, f"MuJoCo and the MPM fork differ by {err.max() * 1e3:.3f} mm"
    names = [n for n, *_ in mj_parts]
    assert names == list(PARTS)
    # the one geometry's own numbers: 30 mm tines, the row 19 mm across at the head, 12 at the tips
    tines = fork.tines()
    assert [t.b_m[2] - t.a_m[2] for t in tines] == pytest.approx([fork.TINE_LENGTH_M - fork.TINE_RADIUS_M] * 4)
    assert fork.head_sdf(np.array([[tines[0].a_m[0] - fork.TINE_RADIUS_M, 0, -fork.TINE_LENGTH_M]]))[0] == pytest.approx(0, abs=1e-9)
    assert 2 * (tines[-1].a_m[0] + fork.TINE_RADIUS_M) == pytest.approx(0.019)
    assert 2 * (tines[-1].b_m[0] + fork.TINE_RADIUS_M) == pytest.approx(0.012)


def test_the_engine_evaluates_the_same_fork():
    """The MPM engine's box SDF (turned, rounded boxes on Taichi) against the numpy one."""
    import taichi as ti

    import mpm.engine as E
    from mpm import runtime

    runtime.ensure("cpu")
    shape = ForkShape()
    p = _near_surface_points()[:4000].astype(np.float32)
    boxes = np.array([[*b.center_m, *b.half_m, b.angle_y_rad, b.radius_m] for b in shape.boxes], np.float32)
    pts = ti.Vector.field(3, ti.f32, shape=len(p))
    bx = ti.Vector.field(8, ti.f32, shape=len(boxes))
    out = ti.field(ti.f32, shape=len(p))
    n_p, n_b = len(p), len(boxes)
    pts.from_numpy(p)
    bx.from_numpy(boxes)

    @ti.kernel
    def sdf():
        for i in range(n_p):
            phi = 1e9
            for k in range(n_b):
                b = bx[k]
                d, _ = E._box_sdf(pts[i], ti.Vector([b[0], b[1], b[2]]), ti.Vector([b[3], b[4], b[5]]), b[6], b[7])
                phi = ti.min(phi, d)
            out[i] = phi

    sdf()
    err = np.abs(out.to_numpy() - shape.sdf_local(p))
    assert err.max() <= 1e-5


def test_the_clearance_model_sees_the_same_lowest_point(mj_parts):
    """Over random tip orientations, the lowest point of the head (tines and bar) from MuJoCo's
    geoms, from the MPM boxes and from skills.geometry.fork_lowest_offset."""
    rng = np.random.default_rng(3)
    head = [part for part in mj_parts if part[0] in HEAD]
    mpm_head = ForkShape().boxes[:5]
    worst = 0.0
    for _ in range(300):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = matrix_from_quat(q)
        low_mj = np.inf
        for _, typ, size, pos, Rg in head:
            if typ == mujoco.mjtGeom.mjGEOM_CAPSULE:
                ends = pos + np.outer([-size[1], size[1]], Rg[:, 2])
                low_mj = min(low_mj, float((ends @ R.T)[:, 2].min()) - size[0])
            else:
                corners = pos + np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size @ Rg.T
                low_mj = min(low_mj, float((corners @ R.T)[:, 2].min()))
        low_mpm = np.inf
        for b in mpm_head:
            inner = np.array(b.half_m) - b.radius_m
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * inner
            world = np.array(b.center_m) + corners @ b._rot().T
            low_mpm = min(low_mpm, float((world @ R.T)[:, 2].min()) - b.radius_m)
        low_sk = fork_lowest_offset(q)
        worst = max(worst, abs(low_mj - low_mpm), abs(low_mj - low_sk), abs(low_mpm - low_sk))
    assert worst <= TOL_M, f"the lowest points differ by {worst * 1e3:.3f} mm"
