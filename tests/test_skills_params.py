"""Skill parameters: registry, validation messages, derivation from food."""
import math

import numpy as np
import pytest

import skills

PLATE = skills.Plate(radius_m=0.11, rim_height_m=0.02, center_m=(0.45, 0.0, 0.008))


def test_registry_has_ten_skills_of_three_kinds():
    assert skills.available() == ["skewer", "scoop", "twirl", "push_pos_x", "push_neg_x", "push_pos_y",
                                  "push_neg_y", "cut", "flip", "dip"]
    assert skills.available("acquisition") == ["skewer", "scoop", "twirl"]
    assert set(skills.available("pre_acquisition")) == {"push_pos_x", "push_neg_x", "push_pos_y", "push_neg_y",
                                                        "cut", "flip"}
    # the dip is for the bite on the fork: never a candidate REPeat simulates or acquires with
    assert skills.available("post_acquisition") == ["dip"] == list(skills.POST_ACQUISITION)


def test_unknown_skill_lists_names():
    with pytest.raises(skills.UnknownSkillError) as e:
        skills.get("stab")
    assert "stab" in str(e.value) and "skewer" in str(e.value)


@pytest.mark.parametrize("cls, kw, text", [
    (skills.Skewer, {"depth_m": 0.2}, "skewer.depth_m = 0.2 is outside [0.01, 0.05] m"),
    (skills.Twirl, {"turns": 0}, "twirl.turns = 0 is outside (0.0, 4.0] turns"),
    (skills.Scoop, {"scoop_pitch_rad": 2.0}, "scoop.scoop_pitch_rad = 2.0 is outside"),
    (skills.Cut, {"depth_below_plate_m": 0.02}, "cut.depth_below_plate_m = 0.02 is outside [0.0, 0.009] m"),
    (skills.PushPosX, {"end_force_n": 20.0}, "push_pos_x.end_force_n = 20.0 is outside"),
    (skills.Flip, {"sweep_speed_m_s": float("nan")}, "flip.sweep_speed_m_s = nan is outside"),
    (skills.Skewer, {"point_xy": (0.0,)}, "skewer.point_xy"),
    (skills.Dip, {"depth_m": 0.08}, "dip.depth_m = 0.08 is outside [0.01, 0.05] m"),
])
def test_bad_parameter_names_parameter_and_range(cls, kw, text):
    with pytest.raises(skills.ParameterError) as e:
        cls(**kw)
    assert text in str(e.value)


def test_unknown_food_class_lists_allowed():
    with pytest.raises(skills.ParameterError) as e:
        skills.FoodItem("pizza", (0, 0, 0))
    assert "pizza" in str(e.value) and "mashed_potato" in str(e.value)


def test_skewer_tines_cross_the_major_axis_and_go_in_by_the_depth():
    food = skills.FoodItem("banana", (0.01, 0.02, 0.0), 0.6, (0.04, 0.02), 0.02, 1.6e-5)
    plan = skills.Skewer.for_food(food, PLATE).plan(food, PLATE)
    contact = plan.phases[[p.name for p in plan.phases].index("contact")]
    R = skills.geometry.matrix_from_quat(contact.tip_quat[-1])
    row = R[:, 0]  # tip frame x: across the row of tines
    assert abs(row[:2] @ food.major_axis) < 1e-9  # perpendicular to the major axis
    assert np.allclose(R[:, 2], [0, 0, -1])        # tines straight down
    assert np.isclose(contact.tip_pos_m[-1, 2], food.height_m - 0.015)
    assert np.allclose(contact.tip_pos_m[-1, :2], food.xy)


def test_scoop_goes_toward_the_nearest_wall():
    food = skills.FoodItem("mashed_potato", (0.05, 0.02, 0.0), 0.0, (0.04, 0.03), 0.02, 2.4e-5)
    s = skills.Scoop.for_food(food, PLATE)
    d = np.asarray(s.end_xy) - np.asarray(s.start_xy)
    assert d @ food.xy > 0.9 * np.linalg.norm(d) * np.linalg.norm(food.xy)  # outward, toward the rim
    assert np.linalg.norm(s.end_xy) < PLATE.radius_m - 0.015                 # stops short of the rim


@pytest.mark.parametrize("name, direction", [("push_pos_x", (1, 0)), ("push_neg_x", (-1, 0)),
                                             ("push_pos_y", (0, 1)), ("push_neg_y", (0, -1))])
def test_push_runs_along_its_axis_and_ends_on_force(name, direction):
    food = skills.FoodItem("rice", (0.0, 0.0, 0.0), 0.2, (0.04, 0.03), 0.015, 1.4e-5)
    plan = skills.get(name).for_food(food, PLATE).plan(food, PLATE)
    push = plan.phases[[p.name for p in plan.phases].index("push")]
    travel = push.tip_pos_m[-1, :2] - plan.phases[0].tip_pos_m[-1, :2]
    assert np.allclose(travel / np.linalg.norm(travel), direction, atol=1e-9)
    assert push.contact and push.end_force_n == pytest.approx(3.0) and push.limit_force_n == pytest.approx(15.0)
    # The push starts behind the item and ends with the item's leading edge at the rim.
    start = plan.phases[0].tip_pos_m[-1, :2]
    assert (start - food.xy) @ np.array(direction) < 0
    assert np.linalg.norm(push.tip_pos_m[-1, :2]) < PLATE.radius_m - 0.01
    # Carried rigidly from first touch, the leading edge would end at (or 5 mm into) the rim:
    # the F/T stop, not the planned length, ends a push that meets the wall.
    d = np.array(direction)
    h = skills.base.half_extent_along(food, d)
    gap = (food.xy - start) @ d - h
    lead_end = (food.xy @ d + h) + (np.linalg.norm(travel) - gap)
    rim = skills.base.rim_distance(food.xy, d, PLATE) + food.xy @ d
    assert rim - 1e-9 <= lead_end <= rim + 0.0051


def test_cut_line_crosses_major_axis_and_leaves_a_bite_sized_piece():
    food = skills.FoodItem("jello", (0.0, 0.0, 0.0), 0.0, (0.08, 0.025), 0.025, 5e-5, bite_sized=False)
    c = skills.Cut.for_food(food, PLATE)
    assert math.isclose(math.cos(c.line_angle_rad - food.major_axis_rad), 0.0, abs_tol=1e-9)
    # The cut point is one piece length in from the end nearest the robot (plate-frame -x here).
    assert c.point_xy[0] == pytest.approx(-0.04 + 0.025)
    plan = c.plan(food, PLATE)
    names = [p.name for p in plan.phases]
    assert names == ["approach", "cut", "flick", "retreat"]
    cut = plan.phases[1]
    # Tines on their side: the row of tines is vertical during the stroke.
    R = skills.geometry.matrix_from_quat(cut.tip_quat[-1])
    assert abs(R[2, 0]) > 0.95


def test_cut_takes_the_end_with_room_and_flicks_the_piece_away_from_the_rest():
    # The end nearest the robot (-x) is against the rim: the piece is cut off the open end and
    # the flick moves it away from the rest of the item (into the open, not over the rim).
    food = skills.FoodItem("tofu", (-0.06, 0.0, 0.0), 0.0, (0.09, 0.025), 0.02, 4.5e-5, "wall", bite_sized=False)
    c = skills.Cut.for_food(food, PLATE)
    assert c.point_xy[0] == pytest.approx(-0.06 + 0.045 - 0.025)
    plan = c.plan(food, PLATE)
    flick = plan.phases[2]
    assert flick.tip_pos_m[-1, 0] - flick.tip_pos_m[0, 0] > 0.015  # toward +x: away from the block
    # Mirrored: the open end is the robot's end: FLAIR's choice, flicked toward -x.
    food2 = skills.FoodItem("tofu", (0.06, 0.0, 0.0), 0.0, (0.09, 0.025), 0.02, 4.5e-5, "wall", bite_sized=False)
    c2 = skills.Cut.for_food(food2, PLATE)
    assert c2.point_xy[0] == pytest.approx(0.06 - 0.045 + 0.025)
    f2 = c2.plan(food2, PLATE).phases[2]
    assert f2.tip_pos_m[-1, 0] - f2.tip_pos_m[0, 0] < -0.015


def _blade_span_along_line(plan: skills.SkillPlan, line: np.ndarray) -> tuple[float, float]:
    """Where along the horizontal unit ``line`` the tine row reaches at the end of the stroke:
    (back end, tip), m, measured from the plate origin."""
    cut = plan.phases[1]
    R = skills.geometry.matrix_from_quat(cut.tip_quat[-1])
    tip = cut.tip_pos_m[-1, :2]
    back = tip - R[:2, 2] * skills.fork.BLADE_LENGTH_M  # tip frame +z runs out of the tips
    a, b = float(back @ line), float(tip @ line)
    return min(a, b), max(a, b)


def _spans(lo: float, hi: float, p: float, half: float) -> bool:
    """The blade [lo, hi] reaches 5 mm past one end of the section [p - half, p + half] (the
    tip's end) and spans it to the other."""
    return (hi >= p + half + 0.0049 and lo <= p - half + 1e-4) or (lo <= p - half - 0.0049 and hi >= p + half - 1e-4)


def test_a_block_the_tines_span_is_cut_straight_across_with_the_tip_past_its_far_side():
    food = skills.FoodItem("tofu", (0.0, 0.0, 0.0), 0.0, (0.06, 0.025), 0.02, 3.0e-5, bite_sized=False)
    c = skills.Cut.for_food(food, PLATE)
    line = np.array([math.cos(c.line_angle_rad), math.sin(c.line_angle_rad)])
    assert abs(line @ food.major_axis) < 1e-9  # straight across
    assert c.blade_reach_m == pytest.approx(0.0125 + skills.pre_acquisition.CUT_TIP_OVERHANG_M)
    lo, hi = _blade_span_along_line(c.plan(food, PLATE), line)
    p = float(np.asarray(c.point_xy) @ line)
    assert hi - lo == pytest.approx(skills.pre_acquisition.CUT_BLADE_REACH_M, rel=1e-6)
    assert _spans(lo, hi, p, 0.0125)


def test_an_item_wider_than_the_blade_has_a_bite_sized_corner_cut_off():
    from perception.classifiers import BITE_MIN_M3

    food = skills.FoodItem("jello", (0.0, 0.0, 0.0), 0.3, (0.09, 0.07), 0.02, 1.3e-4, bite_sized=False)
    c = skills.Cut.for_food(food, PLATE)
    m = food.major_axis
    line = np.array([math.cos(c.line_angle_rad), math.sin(c.line_angle_rad)])
    assert abs(abs(line @ m) - math.sqrt(0.5)) < 1e-9  # 45 deg to both sides of the rectangle
    chord = skills.pre_acquisition.CUT_CORNER_CHORD_M
    assert chord <= skills.pre_acquisition.CUT_BLADE_REACH_M
    lo, hi = _blade_span_along_line(c.plan(food, PLATE), line)
    p = float(np.asarray(c.point_xy) @ line)
    assert _spans(lo, hi, p, chord / 2)
    # The chord's ends lie on two sides of the rectangle: the corner it cuts off is a right
    # isosceles triangle of legs chord / sqrt 2, a bite by volume.
    w = np.array([-m[1], m[0]])
    ends = [np.asarray(c.point_xy) + s * line * chord / 2 for s in (-1, 1)]
    local = [np.array([e @ m, e @ w]) for e in ends]
    half = np.array(food.extent_m) / 2
    on_side = [np.isclose(np.abs(q), half, atol=1e-9) for q in local]
    assert on_side[0].any() and on_side[1].any() and not (on_side[0] == on_side[1]).all()
    assert (chord / math.sqrt(2)) ** 2 / 2 * food.height_m >= BITE_MIN_M3
    # The flick carries the piece away from the rest: outward, toward the corner.
    flick = c.plan(food, PLATE).phases[2]
    move = flick.tip_pos_m[-1, :2] - flick.tip_pos_m[0, :2]
    assert move @ (np.asarray(c.point_xy) - food.xy) > 0.015 * np.linalg.norm(np.asarray(c.point_xy) - food.xy)


def test_the_cut_leaves_the_piece_room_away_from_neighbours():
    food = skills.FoodItem("jello", (0.0, 0.0, 0.0), 0.0, (0.08, 0.06), 0.02, 9.6e-5, bite_sized=False)
    free = skills.Cut.for_food(food, PLATE)
    corner = np.sign(np.asarray(free.point_xy))
    # A neighbour 3 mm beyond the chosen corner: the cut goes to another corner.
    nb_xy = corner * (np.array([0.04, 0.03]) + 0.003 + 0.015)
    nb = skills.FoodItem("tofu", (*nb_xy, 0.0), 0.0, (0.03, 0.03), 0.02, 1.8e-5)
    moved = skills.Cut.for_food(food, PLATE, neighbours=[nb])
    assert (np.sign(np.asarray(moved.point_xy)) != corner).any()
    # A neighbour beyond the opposite corner leaves the choice as it was.
    far = skills.FoodItem("tofu", (*(-nb_xy), 0.0), 0.0, (0.03, 0.03), 0.02, 1.8e-5)
    assert skills.Cut.for_food(food, PLATE, neighbours=[far]).point_xy == free.point_xy


def test_free_run_stops_at_the_rim_or_the_first_neighbour():
    nb = skills.FoodItem("tofu", (0.05, 0.0, 0.0), 0.0, (0.02, 0.02), 0.02, 8e-6)
    assert skills.base.free_run((0.0, 0.0), (1.0, 0.0), PLATE) == pytest.approx(PLATE.radius_m)
    assert skills.base.free_run((0.0, 0.0), (1.0, 0.0), PLATE, [nb]) == pytest.approx(0.04)
    assert skills.base.free_run((0.0, 0.0), (-1.0, 0.0), PLATE, [nb]) == pytest.approx(PLATE.radius_m)
    assert skills.base.free_run((0.0, 0.01), (1.0, 0.0), PLATE, [nb]) == pytest.approx(0.04)  # grazes its side
    assert skills.base.free_run((0.0, 0.011), (1.0, 0.0), PLATE, [nb]) > 0.1  # passes it
    assert skills.base.free_run((0.05, 0.0), (1.0, 0.0), PLATE, [nb]) == 0.0  # starts inside it


def test_flip_tines_parallel_to_major_axis_and_sweep_perpendicular_and_up():
    food = skills.FoodItem("banana", (0.02, 0.0, 0.0), 0.5, (0.03, 0.012), 0.03, 1e-5, resting="on_side")
    plan = skills.Flip.for_food(food, PLATE).plan(food, PLATE)
    sweep = plan.phases[1]
    R = skills.geometry.matrix_from_quat(sweep.tip_quat[0])
    tines_xy = R[:2, 2] / np.linalg.norm(R[:2, 2])
    assert abs(tines_xy @ food.major_axis) > 0.999
    move = sweep.tip_pos_m[-1] - plan.phases[0].tip_pos_m[-1]
    assert abs(move[:2] @ food.major_axis) < 1e-9 and move[2] > 0.005


def test_twirl_rolls_the_requested_turns():
    food = skills.FoodItem("spaghetti", (0.0, 0.0, 0.0))
    plan = skills.Twirl(turns=2).plan(food, PLATE)
    tw = plan.phases[[p.name for p in plan.phases].index("twirl")]
    assert tw.roll_rad[-1] == pytest.approx(-4 * math.pi)


def test_twirl_pickup_tilts_aside_of_a_near_rim_but_never_toward_the_robot():
    away = -skills.base.toward_robot(PLATE)
    need = skills.acquisition.twirl_pickup_room(PLATE)
    # In the open: straight away from the robot (FLAIR's easy direction).
    open_ = skills.Twirl.for_food(skills.FoodItem("spaghetti", (0.0, 0.0, 0.0)), PLATE)
    assert np.allclose(skills.base.dir2(open_.angle_rad)[:2], away)
    # Near the far rim, off to one side: the pickup tilts aside, enough to clear the rim, and
    # still not toward the robot.
    xy = (0.06, -0.075)
    assert skills.base.rim_distance(xy, away, PLATE) < need
    t = skills.Twirl.for_food(skills.FoodItem("spaghetti", (*xy, 0.0)), PLATE)
    d = skills.base.dir2(t.angle_rad)[:2]
    assert d @ away > 0.05
    assert skills.base.rim_distance(xy, d, PLATE) >= need
    # The plan's pickup goes that way.
    plan = t.plan(skills.FoodItem("spaghetti", (*xy, 0.0)), PLATE)
    pick = plan.phases[[p.name for p in plan.phases].index("pickup")]
    move = pick.tip_pos_m[-1, :2] - pick.tip_pos_m[0, :2]
    assert move @ d > 0.9 * np.linalg.norm(move)
    # A 2 cm rim: how far the pickup carries the tip out before it has risen 18 mm (above the rim
    # from 2 mm over the plate), plus the outer tines' offset and 5 mm.
    rise = pick.tip_pos_m[:, 2] - pick.tip_pos_m[0, 2]
    out = (pick.tip_pos_m[:, :2] - pick.tip_pos_m[0, :2]) @ d
    margin = skills.acquisition.TWIRL_RIM_MARGIN_M  # the outer tines' half span, their radius, 5 mm
    below = rise <= 0.018
    first_above = int(np.argmax(~below))
    # between the plan's last sample under the rim's height and its first one over it
    assert out[below].max() + margin <= need + 5e-4 and need <= max(out[below].max(), out[first_above]) + margin + 5e-4


@pytest.mark.parametrize("skill", ["skewer", "twirl"])
def test_the_pickup_is_flairs_the_arm_moves_the_pitch_axis_down_and_back_while_the_wrist_pitches(skill):
    # FLAIR's scooping_pickup: the tool frame moves d/8 along the tines and 3d/4 back while the
    # wrist pitches to 0.4 pi, d = 0.140083 m from the pitch axis to the tip
    food = skills.FoodItem("banana" if skill == "skewer" else "spaghetti", (0.01, 0.02, 0.0), 0.3, (0.04, 0.03),
                           0.02, 2e-5)
    plan = skills.get(skill).for_food(food, PLATE).plan(food, PLATE)
    pick = plan.phases[[p.name for p in plan.phases].index("pickup")]
    d = 0.045083 + 0.095
    R = [skills.geometry.matrix_from_quat(q) for q in pick.tip_quat]
    # the pitch axis lies d up the tines from the tip (the tip frame's +z runs out of the tines)
    axis = np.array([p - d * Rk[:, 2] for p, Rk in zip(pick.tip_pos_m, R, strict=True)])
    face = R[0][:, 1]  # the face normal the tines tilt toward
    start = pick.tip_pos_m[0] - d * np.array([0.0, 0.0, -1.0])  # before the pickup: tines straight down
    moved = axis - start
    share = (pick.pitch_rad - pick.pitch_rad[0]) / (pick.pitch_rad[-1] - pick.pitch_rad[0])
    expect = share[:, None] * (-d / 8 * np.array([0.0, 0.0, 1.0]) - 0.75 * d * np.array([face[0], face[1], 0.0]))
    assert np.allclose(moved, expect, atol=2e-3)
    assert pick.pitch_rad[-1] == pytest.approx(0.4 * math.pi)
    # the tip comes ~3 cm forward and rises ~8 cm
    end = pick.tip_pos_m[-1] - pick.tip_pos_m[0]
    assert end[2] == pytest.approx(d * (7 / 8 - math.cos(0.4 * math.pi)), abs=0.003)


def _sauce(x=0.02, y=-0.01, height=0.03):
    return skills.FoodItem(skills.UNKNOWN_FOOD, (x, y, 0.0), 0.0, (0.05, 0.05), height, 4e-5)


def test_dip_goes_straight_down_into_the_sauce_by_its_depth_at_the_dip_pitch_and_back_up():
    # feeding-deployment's dip: 0.02 m into the sauce, the wrist at 0.3 pi; FLAIR's: straight
    # down from 5 cm above, straight back up
    sauce = _sauce()
    plan = skills.Dip.for_food(sauce, PLATE).plan(sauce, PLATE)
    assert [p.name for p in plan.phases] == ["approach", "dip", "extract"]
    dip = plan.phases[1]
    assert np.isclose(dip.tip_pos_m[-1, 2], 0.03 - 0.02)
    every = np.concatenate([p.tip_pos_m for p in plan.phases])
    assert np.allclose(every[:, :2], sauce.xy)  # no sideways motion
    assert np.isclose(every[:, 2].max(), 0.03 + 0.05)
    assert np.allclose(np.concatenate([p.pitch_rad for p in plan.phases]), 0.3 * math.pi)
    assert np.isclose(plan.phases[-1].tip_pos_m[-1, 2], plan.phases[0].tip_pos_m[0, 2])
    assert dip.contact and not plan.phases[0].contact


def test_dip_into_a_shallow_puddle_stops_above_the_plate():
    from skills.acquisition import PLATE_CLEARANCE_M
    from skills.geometry import fork_lowest_offset

    puddle = _sauce(height=0.006)
    plan = skills.Dip(depth_m=0.05).plan(puddle, PLATE)
    low = min(float((p.tip_pos_m[:, 2] + [fork_lowest_offset(q) for q in p.tip_quat]).min()) for p in plan.phases)
    assert low >= PLATE_CLEARANCE_M - 1e-9
    assert skills.Dip.for_food(puddle, PLATE).depth_m == 0.01
