"""Batched candidate simulation: a push moves a granular item toward the wall, where the rim
holds it (physics through mpm, plans from skills); what is simulated and how fast."""
import numpy as np
import pytest

import mpm
import skills
from repeat_feeding.simulate import QUALITY, Quality, SimItem, reach, simulate_candidates, speedup_for, window_plan


def rice_item(x: float, y: float = 0.0, food_class: str = "rice"):
    food = skills.FoodItem(food_class, (x, y, 0.0), 0.0, (0.03, 0.03), 0.015, 1.35e-5, "isolated", True)
    helper = mpm.Scene(lower=(-0.2, -0.2, -0.1), upper=(0.2, 0.2, 0.2), dx=QUALITY[Quality.FAST].dx_m)
    pos, vol = helper.sample_box((x - 0.015, y - 0.015, 0.0005), (x + 0.015, y + 0.015, 0.015), 2.0)
    return food, SimItem(food, pos, np.tile([0.95, 0.95, 0.9], (len(pos), 1)), food_class, vol)


def test_window_plan_keeps_contact_and_speeds_up():
    plate = skills.Plate(0.11, 0.02)
    food, _ = rice_item(0.0)
    plan = skills.get("push_pos_x").for_food(food, plate).plan(food, plate)
    w, dur = window_plan(plan, speedup=4.0, settle_s=0.1)
    push = [p for p in plan.phases if p.name == "push"][0]
    assert [p.name for p in w.phases][:2] == ["approach", "push"]
    assert w.phases[0].t_s[0] >= 0.0
    # the contact part sped up four times, then 0.1 s of simulated settling
    assert dur == pytest.approx((push.t_s[-1] - plan.phases[0].t_s[-1]) / 4.0 + 0.1, rel=1e-9)
    wp = [p for p in w.phases if p.name == "push"][0]
    assert np.allclose(wp.tip_pos_m, push.tip_pos_m)  # same path, only faster


def _peaks(plan):
    v_peak = a_peak = 0.0
    for p in plan.phases:
        if p.contact and len(p.t_s) > 2:
            v = np.diff(p.tip_pos_m, axis=0) / np.diff(p.t_s)[:, None]
            a = np.diff(v, axis=0) / (0.5 * (p.t_s[2:] - p.t_s[:-2]))[:, None]
            v_peak = max(v_peak, np.linalg.norm(v, axis=1).max())
            a_peak = max(a_peak, np.linalg.norm(a, axis=1).max())
    return v_peak, a_peak


@pytest.mark.parametrize("skill", ["push_pos_x", "cut", "flip"])
def test_speedup_keeps_tip_speed_and_acceleration_in_bounds(skill):
    plate = skills.Plate(0.11, 0.02)
    food, _ = rice_item(0.0, food_class="banana")
    plan = skills.get(skill).for_food(food, plate).plan(food, plate)
    q = QUALITY[Quality.FAST]
    s = speedup_for(plan, "fast")
    v_peak, a_peak = _peaks(plan)
    assert 1.0 <= s <= q.max_speedup
    assert s * v_peak <= q.max_speed_m_s * (1 + 1e-9)
    assert s * s * a_peak <= q.max_accel_m_s2 * (1 + 1e-9)
    # one of the three limits is what stops it (it is the largest allowed)
    assert max(s / q.max_speedup, s * v_peak / q.max_speed_m_s, s * s * a_peak / q.max_accel_m_s2) > 0.999
    assert speedup_for(plan, "full") == 1.0


def test_reach_leaves_out_far_bystanders_but_not_neighbours():
    plate = skills.Plate(0.11, 0.02)
    food, target = rice_item(0.03)
    _, far = rice_item(-0.06, 0.06)  # behind the fork, away from the push
    _, near = rice_item(0.03, -0.035)  # 5 mm beside the target
    _, ahead = rice_item(0.085, 0.0)  # on the push path, by the rim
    plan = skills.get("push_pos_x").for_food(food, plate).plan(food, plate)
    w, _ = window_plan(plan, speedup_for(plan, "fast"), 0.05)
    assert reach([target, far, near, ahead], w) == (0, 2, 3)
    assert reach([far, target], w) == (1,)


def test_bystanders_are_in_the_outcome_where_they_were():
    plate = skills.Plate(0.11, 0.02)
    food, target = rice_item(0.04)
    _, far = rice_item(-0.06, 0.06)
    plans = {"push_pos_x": skills.get("push_pos_x").for_food(food, plate).plan(food, plate)}
    cam = mpm.Camera.look_at((0, 0, 0.4), (0, 0, 0), (0, 1, 0), width=64, height=48, fov_deg=45)
    (out,) = simulate_candidates([target, far], plate, plans, cam, "fast", "cpu")
    assert out.error is None
    assert np.array_equal(out.positions_m[out.item_slices[1]], far.positions_m)
    assert out.positions_m[out.item_slices[0]][:, 0].mean() > target.positions_m[:, 0].mean() + 0.005
    # the bystander is drawn too: pixels where it lies are food-coloured, not plate
    u, v, z = cam.project(far.positions_m.mean(axis=0, keepdims=True))
    assert out.depth[int(round(v[0])), int(round(u[0]))] > 0


def test_a_diverging_candidate_is_dropped_and_the_others_finish(monkeypatch):
    """One copy of the batch diverges (made to, once, after real simulation steps): that
    candidate is dropped with the reason; the others are simulated to their end."""
    plate = skills.Plate(0.11, 0.02)
    food, target = rice_item(0.04)
    plans = {a: skills.get(a).for_food(food, plate).plan(food, plate) for a in ("push_pos_x", "push_neg_x")}
    calls = []
    real_run = mpm.Scene.run

    def run(self, seconds):
        real_run(self, seconds)
        calls.append(self.time)
        if len(calls) == 2:
            raise mpm.SimulationDiverged(self.time, "rice", 7, 1, "became NaN or infinite")

    monkeypatch.setattr(mpm.Scene, "run", run)
    cam = mpm.Camera.look_at((0, 0, 0.4), (0, 0, 0), (0, 1, 0), width=32, height=24, fov_deg=45)
    out = simulate_candidates([target], plate, plans, cam, "fast", "cpu")
    assert [o.action for o in out] == ["push_pos_x", "push_neg_x"]
    assert out[1].error is not None and "diverged" in out[1].error and out[1].positions_m is None
    assert out[0].error is None
    assert out[0].positions_m[:, 0].mean() > target.positions_m[:, 0].mean() + 0.005  # pushed on to its end
    assert len(calls) > 2


def test_food_at_a_cropped_edge_is_detected():
    """The domain is cropped to where the candidates act; food that gets to a cropped side
    anyway (held there by the engine's wall, not by the plate) must not pass for an outcome."""
    from repeat_feeding.simulate import _at_a_cut_edge, build_scene

    plate = skills.Plate(0.11, 0.02)
    _, target = rice_item(0.0)
    cropped, _ = build_scene([target], plate, "fast", "cpu", batch=1, xy_box=np.array([-0.04, -0.04, 0.04, 0.04]))
    whole, _ = build_scene([target], plate, "fast", "cpu", batch=1)
    inside = np.array([[0.0, 0.0, 0.005], [0.03, -0.02, 0.005]])
    at_cut = np.array([[0.0, 0.0, 0.005], [cropped.lower[0] + 2 * cropped.dx, 0.0, 0.005]])
    assert not _at_a_cut_edge(cropped, inside, plate, "fast")
    assert _at_a_cut_edge(cropped, at_cut, plate, "fast")
    # the uncropped domain ends at the plate: food there is held by the rim, which is real
    by_rim = np.array([[whole.lower[0] + 2 * whole.dx, 0.0, 0.005]])
    assert not _at_a_cut_edge(whole, by_rim, plate, "fast")
