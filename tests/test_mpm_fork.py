"""The fork driven by a SkillPlan: push with the F/T stop, cut, flip; sensor kinematics."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import ndimage

import mpm
import skills
from mpm.geometry import PITCH_OFFSET_M, forkbase_to_tip, sensor_pose
from mpm.sensor import ForkDriver
from skills.geometry import matrix_from_quat, tine_frame

DOWN_FACING_X = tine_frame((0, 0, -1), (0, 1, 0))  # tines down, face normal +x (a pusher)
ON_SIDE_ALONG_Y = tine_frame((0, 1, 0), (0, 0, 1))  # tines along +y, row vertical, face +x


def _phase(name, t, pos, q, limit=30.0, end=None, contact=False, roll=0.0):
    t = np.asarray(t, float)
    n = len(t)
    return skills.Phase(name, t, np.asarray(pos, float), np.tile(q, (n, 1)), np.zeros(n), np.full(n, roll), limit, end, contact)


def _components(x: np.ndarray, cell: float) -> list[int]:
    """Sizes of the face-connected components of the particles' occupancy grid, largest first."""
    idx = np.floor((x - x.min(0)) / cell).astype(int)
    occ = np.zeros(idx.max(0) + 1, bool)
    occ[tuple(idx.T)] = True
    lab, _ = ndimage.label(occ)
    return sorted(np.bincount(lab[tuple(idx.T)])[1:].tolist(), reverse=True)


def test_sensor_frame_matches_the_utensil_forward_kinematics():
    """kinematics.md section 5: feeding_utensil_tip at pitch 0.5 rad sits at (0, 0.067159,
    0.315434) in the Gen3 end_effector_link; forkbase is 0.153 m out along its z."""
    ee_to_base = np.eye(4)
    ee_to_base[:3, :3] = matrix_from_quat(np.array([0.5000002, -0.4999998, -0.5, -0.5]))
    ee_to_base[:3, 3] = (0, 0, 0.153)
    tip = ee_to_base @ forkbase_to_tip(0.5, 0.0)
    assert np.allclose(tip[:3, 3], (0.0, 0.067159, 0.315434), atol=2e-6)
    T = sensor_pose(tip[:3, 3], tip[:3, :3], 0.5, 0.0)
    assert np.allclose(T, ee_to_base, atol=1e-6)
    assert np.linalg.norm(forkbase_to_tip(0.0, 0.0)[:3, 3]) == pytest.approx(PITCH_OFFSET_M + 0.045083 + 0.095)


def test_end_force_rebases_the_plan_without_a_jump():
    q = DOWN_FACING_X
    plan = skills.SkillPlan("push", (
        _phase("push", [0.0, 1.0], [[0, 0, 0], [0.1, 0, 0]], q, end=1.0),
        _phase("retreat", [1.1, 1.2], [[0.1, 0, 0], [0.1, 0, 0.05]], q),
    ))
    d = ForkDriver(plan, start_s=2.0, offset_m=np.zeros(3))
    assert np.allclose(d.pose(2.5).tip_pos_m, (0.05, 0, 0))
    d.check(2.5, 0.5)  # below the threshold: nothing happens
    assert not d.events
    d.check(2.5, 1.5)
    assert [e.kind for e in d.events] == ["end_force"] and d.events[0].phase == "push"
    assert d.phase_index(2.5) == 1
    assert np.allclose(d.pose(2.5).tip_pos_m, (0.05, 0, 0))  # continues from where it stopped
    assert np.allclose(d.pose(2.6).tip_pos_m, (0.05, 0, 0.05))  # retreat runs now
    d.check(2.55, 40.0)  # above limit_force_n: a fault freezes the fork
    assert d.faulted and d.events[-1].kind == "limit_force"
    assert np.allclose(d.motion(2.7, 0.01)[1], 0.0)


def test_push_moves_food_and_stops_at_the_rim_on_the_force_threshold():
    plate = skills.Plate(radius_m=0.045, rim_height_m=0.02)
    z = 0.003
    plan = skills.SkillPlan("push_pos_x", (
        _phase("approach", [0.0, 0.05], [[-0.025, 0, 0.03], [-0.025, 0, z]], DOWN_FACING_X),
        _phase("push", [0.06, 0.76], [[-0.025, 0, z], [0.045, 0, z]], DOWN_FACING_X, limit=20.0, end=0.5, contact=True),
        _phase("retreat", [0.8, 0.9], [[0.045, 0, z], [0.045, 0, 0.04]], DOWN_FACING_X),
    ), plate=plate)
    s = mpm.Scene(lower=(-0.065, -0.065, -0.025), upper=(0.065, 0.065, 0.06), dx=0.004)
    b = s.add_food(mpm.foods.get("tofu"), (-0.01, -0.01, 0.0005), (0.01, 0.01, 0.0205))
    s.add_plate(plate, friction=0.5)
    s.add_fork(plan, friction=0.3, ft_rate_hz=500)
    x0 = s.positions(b)[:, 0].mean()
    s.run(0.75)
    w = s.wrench()
    x = s.positions(b)
    assert x[:, 0].mean() - x0 > 0.015  # the food moved along +x
    assert x[:, 0].max() < plate.radius_m + 0.002  # and stopped at the rim
    ends = [e for e in w.events if e.kind == "end_force"]
    assert len(ends) == 1 and ends[0].phase == "push" and ends[0].force_n >= 0.5
    assert ends[0].t_s < 0.76  # ended before its last sample
    assert s.fork_pose().tip_pos_m[0] < 0.035  # the fork did not crush the food into the rim
    assert np.all(np.diff(w.t_s) > 0) and len(w.t_s) == pytest.approx(0.75 * 500, abs=2)
    pushing = (w.phase_index == 1) & (w.t_s < ends[0].t_s - 0.1)
    assert np.median(w.force_world_n[pushing, 0]) < 0  # the food resists the push (-x on the fork)


def test_cut_splits_a_block_into_two_pieces():
    """FLAIR's cut: tines on their side, down through the food, then a 2 cm flick."""
    plate = skills.Plate(radius_m=0.045, rim_height_m=0.015)
    yt, zb = 0.02, 0.009  # tip y; tip height at the bottom (the 19 mm tine row is vertical)
    plan = skills.SkillPlan("cut", (
        _phase("approach", [0.0, 0.05], [[0, yt, 0.045], [0, yt, 0.035]], ON_SIDE_ALONG_Y, roll=math.pi / 2),
        dataclasses.replace(_phase("cut", [0.06, 0.29], [[0, yt, 0.035], [0, yt, zb]], ON_SIDE_ALONG_Y, contact=True,
                                   roll=math.pi / 2), plate_press_m=0.0),  # a cut's stroke (leaves a crack)
        _phase("flick", [0.32, 0.42], [[0, yt, zb], [0.02, yt, zb]], ON_SIDE_ALONG_Y, contact=True, roll=math.pi / 2),
        _phase("retreat", [0.45, 0.5], [[0.02, yt, zb], [0.02, yt, 0.05]], ON_SIDE_ALONG_Y, roll=math.pi / 2),
    ), plate=plate)
    s = mpm.Scene(lower=(-0.065, -0.065, -0.025), upper=(0.065, 0.065, 0.07), dx=0.004)
    b = s.add_food(mpm.foods.get("tofu"), (-0.02, -0.012, 0.0005), (0.02, 0.012, 0.0165))
    s.add_plate(plate, friction=0.5)
    s.add_fork(plan, friction=0.3)
    assert len(_components(s.positions(b), 0.003)) == 1
    s.run(0.5)
    sizes = _components(s.positions(b), 0.003)
    n = s.n_particles
    assert len(sizes) >= 2 and sizes[0] + sizes[1] > 0.97 * n and sizes[1] > 0.3 * n
    assert s.wrench().magnitude_n.max() > 0.2  # the fork felt the food


def test_flip_turns_a_banana_slice_from_its_side_onto_a_face():
    """REPeat's flip: tines beside the slice, parallel to its major axis, then a quick move
    perpendicular to the axis and slightly upward."""
    R, T = 0.015, 0.01
    plate = skills.Plate(radius_m=0.05, rim_height_m=0.015)
    s = mpm.Scene(lower=(-0.065, -0.065, -0.025), upper=(0.065, 0.065, 0.065), dx=0.004)
    banana = mpm.foods.get("banana")
    x, vol = s.sample_box((-T / 2, -R, 0.0005), (T / 2, R, 2 * R + 0.0005), banana.particles_per_cell)
    x = x[np.hypot(x[:, 1], x[:, 2] - R - 0.0005) <= R]  # a disc standing on its rim, axis x
    b = s.add_food(banana, positions=x, particle_volume_m3=vol)
    s.add_plate(plate, friction=0.5)
    yt, zt = 0.03, 0.022
    plan = skills.SkillPlan("flip", (
        _phase("approach", [0.0, 0.05], [[-0.014, yt, zt], [-0.014, yt, zt]], ON_SIDE_ALONG_Y),
        _phase("flip", [0.06, 0.16], [[-0.014, yt, zt], [0.006, yt, zt + 0.008]], ON_SIDE_ALONG_Y, contact=True),
        _phase("retreat", [0.2, 0.3], [[0.006, yt, zt + 0.008], [0.006, yt, 0.05]], ON_SIDE_ALONG_Y),
    ), plate=plate)
    s.add_fork(plan, friction=0.3)

    def face_normal(p):
        c = p - p.mean(0)
        return np.linalg.eigh(c.T @ c)[1][:, 0]  # axis of least extent

    assert abs(face_normal(s.positions(b))[2]) < 0.05
    s.run(0.35)
    p = s.positions(b)
    assert abs(face_normal(p)[2]) > 0.95  # lies on a flat face now
    assert p[:, 2].max() < T + 0.006  # and is as low as its thickness


def test_food_pressed_by_the_fork_into_the_plate_stays_on_it_and_the_fork_feels_it():
    """The plate wins over the fork: a stroke that ends at the plate surface (the cut's) pins
    the food against it instead of driving particles through the thin plate."""
    plate = skills.Plate(radius_m=0.045, rim_height_m=0.015)
    s = mpm.Scene(lower=(-0.05, -0.05, -0.03), upper=(0.05, 0.05, 0.05), dx=0.006)
    b = s.add_food(mpm.foods.get("tofu"), (-0.012, -0.012, 0.0005), (0.012, 0.012, 0.0125))
    s.add_plate(plate, friction=0.5, thickness_m=0.012)
    plan = skills.SkillPlan("press", (
        _phase("press", [0.0, 0.1, 0.25], [[0, 0, 0.03], [0, 0, 0.001], [0, 0, 0.001]], DOWN_FACING_X, contact=True),
    ), plate=plate)
    s.add_fork(plan, friction=0.3)
    s.run(0.25)
    z = s.positions(b)[:, 2]
    # nothing pressed through the plate surface (with the fork applied last, particles sank 2.5 mm)
    assert z.min() > -0.25 * s.dx
    w = s.wrench()
    late = w.t_s > 0.15
    assert np.median(w.force_world_n[late, 2]) > 0.1  # the pinned food pushes back up on the fork, N
