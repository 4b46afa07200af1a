"""SkillPlan: the one trajectory type. Exact JSON round trip, validation with indices, sampling."""
import json

import numpy as np
import pytest

import skills
from skills.geometry import tine_frame

Q = tine_frame([0, 0, -1], [1, 0, 0])


def make_plan():
    T = 4
    a = skills.Phase("approach", np.linspace(0, 1, T) * 0.1 + 1 / 3, np.random.default_rng(0).normal(size=(T, 3)),
                     np.tile(Q, (T, 1)), np.linspace(0, 0.3, T), np.zeros(T), limit_force_n=20.0)
    b = skills.Phase("push", np.linspace(1.0, 2.0, 3), np.zeros((3, 3)), np.tile(Q, (3, 1)), np.zeros(3),
                     np.linspace(0, -4 * np.pi, 3), limit_force_n=15.0, end_force_n=3.0, contact=True)
    return skills.SkillPlan("push_pos_x", (a, b), {"distance_m": 0.1 / 3}, skills.Plate(), {"food_class": "rice"})


def test_json_round_trip_is_exact():
    p = make_plan()
    q = skills.SkillPlan.from_json(p.to_json())
    assert q.equals(p)
    assert q.to_json() == p.to_json()
    assert json.loads(p.to_json())["schema_version"] == skills.PLAN_SCHEMA_VERSION


def test_every_real_skill_round_trips():
    plate = skills.Plate()
    food = skills.FoodItem("tofu", (0.02, -0.01, 0.0), 0.3, (0.04, 0.02), 0.02, 1.6e-5)
    for name in skills.available():
        p = skills.get(name).for_food(food, plate).plan(food, plate)
        assert skills.SkillPlan.from_json(p.to_json()).equals(p), name


def test_phases_must_follow_in_time():
    p = make_plan()
    a, b = p.phases
    late = skills.Phase("push", b.t_s - 5.0, b.tip_pos_m, b.tip_quat, b.pitch_rad, b.roll_rad, 15.0)
    with pytest.raises(skills.PlanFormatError, match="not after phase 0"):
        skills.SkillPlan("x", (a, late))


def test_end_force_must_be_below_limit():
    a = make_plan().phases[0]
    with pytest.raises(skills.PlanFormatError, match="below limit_force_n"):
        skills.Phase("p", a.t_s, a.tip_pos_m, a.tip_quat, a.pitch_rad, a.roll_rad, limit_force_n=5.0, end_force_n=8.0)


def test_limit_force_is_required_and_positive():
    a = make_plan().phases[0]
    with pytest.raises(skills.PlanFormatError, match="limit_force_n"):
        skills.Phase("p", a.t_s, a.tip_pos_m, a.tip_quat, a.pitch_rad, a.roll_rad, limit_force_n=0.0)


def test_shape_mismatch_is_named():
    a = make_plan().phases[0]
    with pytest.raises(skills.PlanFormatError, match="pitch_rad has 2 samples"):
        skills.Phase("p", a.t_s, a.tip_pos_m, a.tip_quat, a.pitch_rad[:2], a.roll_rad, limit_force_n=5.0)


def test_schema_version_checked():
    d = make_plan().to_dict()
    d["schema_version"] = 99
    with pytest.raises(skills.PlanFormatError, match="schema_version 99"):
        skills.SkillPlan.from_dict(d)


def test_sample_interpolates_and_clamps():
    p = make_plan()
    s0 = p.sample(-1.0)
    assert np.allclose(s0.tip_pos_m, p.phases[0].tip_pos_m[0])
    mid = p.sample(1.5)
    assert mid.phase_index == 1 and np.isclose(mid.roll_rad, -2 * np.pi)
    end = p.sample(99.0)
    assert np.allclose(end.tip_pos_m, p.phases[-1].tip_pos_m[-1])


def test_a_cruising_segment_turns_at_its_rate_between_smooth_ramps():
    import math

    import numpy as np

    from skills.build import Key, PhaseBuilder
    from skills.geometry import tine_frame

    k = Key(np.array([0.0, 0.0, 0.05]), tine_frame([0, 0, -1], [0, 1, 0]))
    b = PhaseBuilder(k).move("roll", [k.moved(roll=-4 * math.pi)], 0.03, 20.0, angular_speed_rad_s=1.0,
                             cruise_ramp_s=0.5)
    ph = b.phases[0]
    t, roll = ph.t_s, ph.roll_rad
    rate = np.gradient(roll, t)
    assert np.isclose(roll[-1], -4 * math.pi) and np.isclose(t[-1] - t[0], 4 * math.pi + 0.5)
    assert np.isclose(np.abs(rate).max(), 1.0, atol=0.02)  # the cap, not 1.875 times the mean
    # the profile itself, finely: from rest to rest, its rate and acceleration without a step
    from skills.build import _cruise

    dur, ramp = 4 * math.pi + 0.5, 0.5
    tt = np.linspace(0.0, dur, 20001)
    w = _cruise(tt, dur, ramp) * 4 * math.pi
    v = np.gradient(w, tt)
    acc = np.gradient(v, tt)
    assert np.isclose(w[0], 0.0) and np.isclose(w[-1], 4 * math.pi)
    assert abs(v[0]) < 1e-3 and abs(v[-1]) < 1e-3 and np.isclose(v.max(), 1.0, atol=1e-3)
    assert np.abs(np.diff(v)).max() < 0.01 and np.abs(np.diff(acc)).max() < 0.05
    assert np.isclose(np.abs(acc).max(), 1.5 / ramp, rtol=0.01)  # a smoothstep's peak slope, 1.5 / ramp
