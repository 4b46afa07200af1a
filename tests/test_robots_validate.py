"""Validation: produced trajectories respect the limits; colliding / unreachable / malformed
trajectories are reported with the right reason."""
import json
import re

import numpy as np
import pytest

import robots
import skills
from skills.build import Key, PhaseBuilder
from skills.geometry import tine_frame

DOWN_FRAME = tine_frame([0, 0, -1], [0, 1, 0])


def vertical_plan(z_top=0.06, z_bottom=0.004, x=0.0, y=0.0, contact=True):
    b = PhaseBuilder(Key(np.array([x, y, z_top]), DOWN_FRAME))
    b.move("approach", [Key(np.array([x, y, 0.02]), DOWN_FRAME)], 0.05, 20.0)
    b.move("contact", [Key(np.array([x, y, z_bottom]), DOWN_FRAME)], 0.02, 20.0, contact=contact)
    b.move("retreat", [Key(np.array([x, y, z_top]), DOWN_FRAME)], 0.05, 20.0)
    return skills.SkillPlan("vertical", tuple(b.phases))


@pytest.mark.parametrize("name", robots.available())
def test_feasible_plan_and_limits_hold_on_every_sample(name):
    r = robots.load(name)
    rep = robots.validate(r, vertical_plan())
    assert rep.feasible, rep.reasons
    tr = rep.trajectory
    lim = r.limits
    assert np.all(np.abs(tr.qd) <= lim.velocity * (1 + 1e-6))
    assert np.all(np.abs(tr.qdd) <= lim.acceleration * (1 + 1e-6))
    jerk = np.abs(np.diff(tr.qdd, axis=0)) / tr.dt_s
    assert np.all(jerk <= lim.jerk * (1 + 1e-6) + 1e-9)
    lo, hi = lim.position_min, lim.position_max
    assert np.all((tr.q >= lo - 1e-9) & (tr.q <= hi + 1e-9))
    # The executed tip passes through every planned waypoint (IK residual) and stays on the path.
    assert np.max(rep.ik_pos_err_m) < 1e-3
    assert rep.tip_deviation_m < 2e-3
    json.loads(rep.to_json())  # JSON-serializable


def test_plan_through_the_table_is_a_collision():
    r = robots.load("kinova_gen3_7dof")
    # Push the tines 3 cm below the plate: the plate is in the way (and deeper than any
    # intended contact), so validation must report a collision, not raise.
    rep = robots.validate(r, vertical_plan(z_bottom=-0.03))
    assert not rep.feasible
    assert any(v.kind == "collision" for v in rep.violations), rep.reasons
    assert any("plate" in s for s in rep.reasons)


def test_tine_contact_outside_contact_phase_is_reported():
    r = robots.load("franka_panda")
    rep = robots.validate(r, vertical_plan(z_bottom=-0.004, contact=False))
    assert not rep.feasible
    assert any("outside a contact phase" in s for s in rep.reasons), rep.reasons


def test_unreachable_plan_reports_ik_with_waypoint():
    r = robots.load("kinova_gen3_6dof")
    rep = robots.validate(r, vertical_plan(x=1.5, y=0.0))  # 1.95 m from the base: out of reach
    assert not rep.feasible
    ik = [v for v in rep.violations if v.kind == "ik"]
    assert ik and ik[0].waypoint is not None
    assert "unreachable" in rep.reasons[0]


def test_too_fast_plan_is_slowed_to_the_limits_not_violated():
    r = robots.load("kinova_gen3_7dof")
    plan = vertical_plan()
    fast = skills.SkillPlan("fast", tuple(
        skills.Phase(p.name, p.t_s / 20.0, p.tip_pos_m, p.tip_quat, p.pitch_rad, p.roll_rad, p.limit_force_n,
                     p.end_force_n, p.contact) for p in plan.phases))
    rep = robots.validate(r, fast)
    assert rep.duration_s > 2.0 * rep.planned_duration_s
    assert rep.stretched_segments >= 1
    assert all(rep.peak_qd[j] <= rep.limit_qd[j] * (1 + 1e-6) for j in r.joints)


@pytest.mark.parametrize("bad, what", [("nan", "index 2"), ("time", "index 3")])
def test_malformed_trajectory_value_error_names_index(bad, what):
    T = 5
    t = np.linspace(0, 1, T)
    pos = np.zeros((T, 3)) + [0, 0, 0.05]
    if bad == "nan":
        pos[2, 1] = np.nan
    else:
        t[3] = t[2]
    with pytest.raises(ValueError) as e:
        skills.Phase("approach", t, pos, np.tile(DOWN_FRAME, (T, 1)), np.zeros(T), np.zeros(T), limit_force_n=10.0)
    assert what in str(e.value)


def test_report_says_why_in_summary():
    r = robots.load("kinova_gen3_6dof")
    rep = robots.validate(r, vertical_plan(x=1.5))
    text = rep.summary()
    assert "INFEASIBLE" in text and "unreachable" in text


def _pressed_cut(robot, depth_m):
    import dataclasses

    from robots.validation_cases import food_at

    food = food_at("cut", 0.0, 0.0, 0.0)
    cut = dataclasses.replace(skills.get("cut").for_food(food, robot.plate), depth_below_plate_m=depth_m)
    return cut.plan(food, robot.plate)


def test_a_declared_press_into_the_plate_is_accepted_and_no_more():
    """FLAIR presses its cut 9 mm into a compliant plate: the plan declares the tines' press
    (plate_press_m), validation accepts exactly that, and the same motion without the
    declaration is a collision with the plate."""
    import dataclasses

    r = robots.load("kinova_gen3_7dof")
    plan = _pressed_cut(r, 0.009)
    press = {p.name: p.plate_press_m for p in plan.phases}
    assert press["cut"] == pytest.approx(0.007) and press["flick"] == pytest.approx(0.007)
    rep = robots.validate(r, plan)
    assert rep.feasible, rep.reasons
    undeclared = skills.SkillPlan(plan.skill, tuple(dataclasses.replace(p, plate_press_m=None) for p in plan.phases),
                                  plan.params, plan.plate, plan.food)
    rep = robots.validate(r, undeclared)
    assert not rep.feasible
    deep = [float(m.group(1)) for s in rep.reasons if "tines touch the plate" in s
            for m in [re.search(r"([0-9.]+) mm deep", s)] if m]
    assert deep and deep[0] == pytest.approx(7.0, abs=0.5), rep.reasons  # the declared press, undeclared
    # Declared shallower than it goes: rejected by the difference, not by rounding.
    shallow = skills.SkillPlan(plan.skill, tuple(
        dataclasses.replace(p, plate_press_m=0.003 if p.plate_press_m is not None else None) for p in plan.phases),
        plan.params, plan.plate, plan.food)
    assert not robots.validate(r, shallow).feasible


def test_the_twirl_turns_at_flairs_roll_cap_and_faster_only_within_the_drive_limit():
    import dataclasses

    from robots.validation_cases import food_at

    food = food_at("twirl", 0.02, -0.01, 30.0)
    slow, fast = robots.load("kinova_gen3_7dof"), robots.load("kinova_gen3_7dof", utensil_speed="drive")
    twirl = skills.Twirl.for_food(food, slow.plate)
    # the default cruises at FLAIR's 1 rad/s: nothing to slow, and the roll reaches the cap
    rep = robots.validate(slow, twirl.plan(food, slow.plate))
    assert rep.feasible and np.isclose(rep.duration_s, rep.planned_duration_s, rtol=0.05)
    assert 0.95 <= rep.peak_qd["utensil_roll"] <= 1.0 + 1e-6
    # asked for 3 rad/s: slowed to the cap in force by default, kept with the drives' limit
    quick = dataclasses.replace(twirl, roll_speed_rad_s=3.0).plan(food, slow.plate)
    capped, free = robots.validate(slow, quick), robots.validate(fast, quick)
    assert capped.feasible and free.feasible
    assert capped.peak_qd["utensil_roll"] <= 1.0 + 1e-6 and capped.duration_s > 1.5 * capped.planned_duration_s
    assert free.peak_qd["utensil_roll"] >= 2.9 and np.isclose(free.duration_s, free.planned_duration_s, rtol=0.05)
    for rep in (capped, free):
        lim = (slow if rep is capped else fast).limits
        assert np.all(np.abs(rep.trajectory.qd) <= lim.velocity * (1 + 1e-6))
