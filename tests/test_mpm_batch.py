"""K candidates in one batched simulation: each copy is exactly the single-plan run."""
from __future__ import annotations

import numpy as np

import mpm
import skills
from skills.geometry import tine_frame


def _plan(direction):
    q = tine_frame((0, 0, -1), (-direction[1], direction[0], 0))
    d = np.array([direction[0], direction[1], 0.0])
    t = np.array([0.0, 0.2])
    pos = np.stack([-0.02 * d + (0, 0, 0.004), 0.02 * d + (0, 0, 0.004)])
    ph = skills.Phase("push", t, pos, np.stack([q, q]), np.zeros(2), np.zeros(2), 50.0, None, True)
    return skills.SkillPlan("push", (ph,))


def _scene(batch):
    s = mpm.Scene(lower=(-0.05, -0.05, -0.025), upper=(0.05, 0.05, 0.04), dx=0.005, batch=batch, dt=2e-4)
    b = s.add_box(mpm.materials.Elastic(E=5e3, nu=0.3, density=1000), (-0.008, -0.008, 0.0005), (0.008, 0.008, 0.0125))
    s.add_ground(0.0, friction=0.5)
    return s, b


def test_each_copy_equals_its_own_single_run_bit_for_bit():
    plans = [_plan((1, 0)), _plan((0, -1))]
    batched, b = _scene(2)
    batched.add_fork(plans)
    batched.run(0.1)
    for k, plan in enumerate(plans):
        single, _ = _scene(1)
        single.add_fork(plan)
        single.run(0.1)
        assert np.array_equal(batched.positions(b, copy=k), single.positions(b))
        assert np.array_equal(batched.wrench(copy=k).force_n, single.wrench().force_n)
    x0, x1 = batched.positions(b, copy=0), batched.positions(b, copy=1)
    assert x0[:, 0].mean() > 0.002 and x1[:, 1].mean() < -0.002  # pushed along +x and -y


def test_a_frozen_copy_keeps_its_state_and_the_others_run_on_unchanged():
    plans = [_plan((1, 0)), _plan((0, -1))]
    batched, b = _scene(2)
    batched.add_fork(plans)
    batched.run(0.05)
    held = batched.positions(b, copy=1).copy()
    batched.freeze(1)
    assert batched.frozen(1) and not batched.frozen(0)
    batched.run(0.05)
    assert np.array_equal(batched.positions(b, copy=1), held)  # nothing moved, not even by gravity
    n1 = len(batched.wrench(copy=1).t_s)
    batched.run(0.01)
    assert len(batched.wrench(copy=1).t_s) == n1  # its F/T stopped sampling
    single, _ = _scene(1)
    single.add_fork(plans[0])
    single.run(0.11)
    assert batched.substep_count == single.substep_count
    assert np.array_equal(batched.positions(b, copy=0), single.positions(b))  # copy 0 never noticed


def test_fork_plan_time_runs_with_the_scene_clock():
    s, _ = _scene(1)
    s.add_fork(_plan((1, 0)))
    s.run(0.05)
    assert abs(s.fork_plan_time(0) - s.time) < 1e-12
    s2, _ = _scene(1)
    assert np.isnan(s2.fork_plan_time(0))  # no fork
