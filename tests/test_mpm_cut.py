"""The Cut skill's own plan cuts a bite-sized piece off a block in MPM at the REPeat loop's
resolution ("fast": 6 mm grid, 2 particles per cell), judged on particle data.

A particle is labelled by the side of the planned cut plane it starts on (those within one
particle spacing of the plane are left out). After the plan and a settle the piece and the rest
must be separate 26-connected blobs of occupied cells at the simulation's own grid, each
holding its own side only; the piece is the planned piece; mass is conserved; no particle is
below the plate or inside the fork; and right after the stroke the rest has barely moved (the
blade cuts, it does not shove). Controls that must not separate: the blade stopped above the
plate, a flick without a stroke, an upright push. A geometry test shows why the stroke goes on
down in simulation (the compliant plate, mpm.plate_press).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import ndimage

import mpm
import skills
from mpm.plate_press import lower_edge_height, press_to_plate, swept_fraction
from repeat_feeding.simulate import Quality, speedup_for, window_plan
from skills.plan import concatenate

PLATE = skills.Plate()
BLOCK = (0.06, 0.025, 0.02)  # x (major axis), y (within the tines' straight-across reach), z, m


def _block(food: str, block=BLOCK) -> skills.FoodItem:
    L, W, H = block
    return skills.FoodItem(food, (0.0, 0.0, 0.0), extent_m=(L, W), height_m=H, volume_m3=L * W * H, bite_sized=False)


def _section(cut) -> np.ndarray:
    """Points of the planned cut section through the block: along the cut line over the block's
    width, from the plate up to its top (plate frame, m)."""
    p = np.asarray(cut.point_xy)
    d = np.array([math.cos(cut.line_angle_rad), math.sin(cut.line_angle_rad)])
    s, z = np.meshgrid(np.linspace(-BLOCK[1] / 2, BLOCK[1] / 2, 31), np.linspace(5e-4, BLOCK[2] - 5e-4, 20))
    return np.column_stack([p[0] + s.ravel() * d[0], p[1] + s.ravel() * d[1], z.ravel()])


def test_the_simulated_stroke_sweeps_the_whole_section():
    food = _block("jello")
    cut = skills.get("cut").for_food(food, PLATE)
    plan = cut.plan(food, PLATE)
    # As planned for a rigid plate, the sloping edge leaves a strip under its raised end uncut.
    assert swept_fraction(plan, _section(cut)) < 0.9  # a fifth of the section here
    sim = press_to_plate(plan, mpm.geometry.ForkShape())
    assert swept_fraction(sim, _section(cut)) == 1.0
    end = [p for p in sim.phases if p.name == "cut"][0]
    assert lower_edge_height(mpm.geometry.ForkShape(), end.tip_pos_m[-1], end.tip_quat[-1]) <= 5e-4 + 1e-9
    # Phases without a press are played as planned.
    push = skills.get("push_pos_x").for_food(food, PLATE).plan(food, PLATE)
    assert press_to_plate(push, mpm.geometry.ForkShape()) is push


def _simulate(food: str, plan: skills.SkillPlan, seed: int = 0, quality: Quality = Quality.FAST,
              side_aware: bool = True, block=BLOCK):
    """Run the plan's contact window on the block at a quality of the loop (grid, particles per
    cell, speed-up, settle); returns the scene, the body, initial positions, positions right
    after the stroke (or None) and final positions."""
    q = quality.settings
    dx = q.dx_m
    ppc = q.particles_per_cell or mpm.foods.get(food).particles_per_cell
    windowed, duration = window_plan(plan, speedup_for(plan, quality), q.settle_s)
    pad = 5 * dx
    s = mpm.Scene(lower=(-0.06 - pad, -0.06 - pad, -0.006 - pad), upper=(0.06 + pad, 0.06 + pad, 0.08 + pad),
                  dx=dx, arch="cpu", seed=seed, cfl=q.cfl, side_aware_fork=side_aware)
    s.add_plate(PLATE, rim_width_m=max(0.008, 2 * dx), thickness_m=max(0.004, 2 * dx))
    L, W, H = block
    body = s.add_food(mpm.foods.get(food), (-L / 2, -W / 2, 0.0), (L / 2, W / 2, H), particles_per_cell=ppc)
    s.add_fork(windowed)
    x0 = s.positions(body).copy()
    stroke = [p for p in windowed.phases if p.name == "cut"]
    after_stroke = None
    if stroke:
        s.run(float(stroke[0].t_s[-1]))
        after_stroke = s.positions(body).copy()
    s.run(max(0.0, duration - s.time))
    return s, body, x0, after_stroke, s.positions(body).copy()


def _blobs(x: np.ndarray, origin: np.ndarray, dx: float) -> np.ndarray:
    """26-connected blob id of each particle's cell at the grid spacing dx."""
    idx = np.floor((x - origin) / dx).astype(int)
    occ = np.zeros(idx.max(axis=0) + 2, bool)
    occ[tuple(idx.T)] = True
    lab, _ = ndimage.label(occ, structure=np.ones((3, 3, 3)))
    return lab[tuple(idx.T)]


def _sides(cut, x0: np.ndarray, spacing: float) -> np.ndarray:
    """1 for the piece's side of the planned cut plane, 2 for the rest's, 0 within a spacing."""
    p = np.asarray(cut.point_xy)
    n = np.array([-math.sin(cut.line_angle_rad), math.cos(cut.line_angle_rad)])
    d = (x0[:, :2] - p) @ n
    rest = np.sign(-(p @ n))  # the rest holds the block's centroid
    return np.where(np.abs(d) < spacing, 0, np.where(np.sign(d) == rest, 2, 1))


def _separated(s, cut, x0, x1) -> tuple[bool, dict]:
    spacing = s.dx / 2.0 ** (1 / 3)
    side = _sides(cut, x0, spacing)
    blob = _blobs(x1, s.lower, s.dx)
    piece, rest = np.bincount(blob[side == 1]).argmax(), np.bincount(blob[side == 2]).argmax()
    info = {"blobs": len(np.unique(blob)), "piece_in_its_blob": float(np.mean(blob[side == 1] == piece)),
            "rest_in_its_blob": float(np.mean(blob[side == 2] == rest)), "piece_blob": int(piece),
            "rest_blob": int(rest)}
    ok = piece != rest and info["piece_in_its_blob"] > 0.97 and info["rest_in_its_blob"] > 0.97
    return bool(ok), info


FOODS = ("jello", "tofu", "red_velvet_cake", "banana")


@pytest.mark.slow
@pytest.mark.parametrize("food,seed", [(f, 0) for f in FOODS] + [("jello", 1), ("banana", 2)])
def test_the_cut_skill_separates_a_bite_sized_piece(food, seed):
    item = _block(food)
    cut = skills.get("cut").for_food(item, PLATE)
    plan = cut.plan(item, PLATE)
    s, body, x0, after, x1 = _simulate(food, plan, seed)
    ok, info = _separated(s, cut, x0, x1)
    assert ok, info
    # The piece: what lay on its side of the plane, its volume the planned piece's.
    spacing = s.dx / 2.0 ** (1 / 3)
    side = _sides(cut, x0, spacing)
    blob = _blobs(x1, s.lower, s.dx)
    in_piece = blob == info["piece_blob"]
    vol = float(in_piece.sum()) / len(x1) * float(np.prod(BLOCK))  # particles carry equal rest volumes
    planned = cut.piece_length_m * BLOCK[1] * BLOCK[2]
    assert 0.7 * planned < vol < 1.4 * planned, (vol, planned)
    across = np.array([math.cos(cut.line_angle_rad + math.pi / 2), math.sin(cut.line_angle_rad + math.pi / 2)])
    length = max(float(np.ptp(x1[in_piece, :2] @ across)), BLOCK[1])
    from perception import classifiers

    assert classifiers.bite_sized(vol, length), (vol, length)
    # Every particle still there and finite, nothing below the plate, nothing inside the fork.
    assert len(x1) == len(x0) and np.all(np.isfinite(x1))
    assert x1[:, 2].min() > -1e-3
    pose = s.fork_pose()
    local = (x1 - pose.tip_pos_m) @ pose.tip_R
    assert np.all(s.fork_shape.sdf_local(local) > -1e-4)
    # The blade cut rather than shoved: right after the stroke the rest has barely moved
    # sideways (the old wedge contact pushed it 14 mm away from the blade).
    moved = np.linalg.norm(after[side == 2].mean(axis=0)[:2] - x0[side == 2].mean(axis=0)[:2])
    assert moved < 0.004, moved


def _controls(food: str):
    item = _block(food)
    cut = skills.get("cut").for_food(item, PLATE)
    plan = cut.plan(item, PLATE)
    phases = {p.name: p for p in plan.phases}
    up = np.array([0.0, 0.0, 0.012])
    # the blade stopped 12 mm above the plate (and no press declared): the stroke does not reach
    above = dataclasses.replace(plan, phases=tuple(
        dataclasses.replace(p, tip_pos_m=p.tip_pos_m + (up if p.name != "approach" else 0.0), plate_press_m=None)
        if p.name in ("cut", "flick", "retreat") else p for p in plan.phases))
    # a flick without a stroke: the tines stay above the food during the "stroke" and then flick at the top
    top = phases["cut"].tip_pos_m[0]
    no_stroke = dataclasses.replace(plan, phases=tuple(
        dataclasses.replace(p, tip_pos_m=np.tile(top, (p.n, 1)), plate_press_m=None) if p.name == "cut" else
        dataclasses.replace(p, tip_pos_m=p.tip_pos_m - p.tip_pos_m[0] + top, plate_press_m=None) if p.name in ("flick", "retreat")
        else p for p in plan.phases))
    push = skills.get("push_pos_y").for_food(item, PLATE).plan(item, PLATE)
    return cut, {"blade above the plate": above, "flick without a stroke": no_stroke, "upright push": push}


@pytest.mark.slow
@pytest.mark.parametrize("control", ["blade above the plate", "flick without a stroke", "upright push"])
def test_controls_do_not_separate(control):
    cut, plans = _controls("jello")
    s, body, x0, after, x1 = _simulate("jello", plans[control])
    ok, info = _separated(s, cut, x0, x1)
    assert not ok, info


@pytest.mark.slow
def test_without_side_aware_transfers_jello_closes_again():
    """The reason for CPIC: at a 6 mm grid the elastic block welds back behind a 2 mm blade."""
    item = _block("jello")
    cut = skills.get("cut").for_food(item, PLATE)
    s, body, x0, after, x1 = _simulate("jello", cut.plan(item, PLATE), side_aware=False)
    ok, info = _separated(s, cut, x0, x1)
    assert not ok, info


@pytest.mark.slow
def test_the_split_on_the_full_quality_grid_matches_the_fast_one():
    """--quality full (4 mm grid, each food's own particle density, real-time fork): the same
    piece comes off, within a few millimetres of where the fast simulation puts it."""
    item = _block("tofu")
    cut = skills.get("cut").for_food(item, PLATE)
    plan = cut.plan(item, PLATE)
    centroids = {}
    for quality in (Quality.FAST, Quality.FULL):
        s, body, x0, after, x1 = _simulate("tofu", plan, quality=quality)
        ok, info = _separated(s, cut, x0, x1)
        assert ok, (quality, info)
        side = _sides(cut, x0, s.dx / 2.0 ** (1 / 3))
        centroids[quality] = (x1[side == 1].mean(axis=0), x1[side == 2].mean(axis=0))
    for k in range(2):
        gap = np.linalg.norm(centroids[Quality.FAST][k][:2] - centroids[Quality.FULL][k][:2])
        assert gap < 1.5 * Quality.FAST.settings.dx_m, (k, gap)  # within a cell and a half of the fast grid


def _stroke_then_lift(plan: skills.SkillPlan) -> skills.SkillPlan:
    """The plan's stroke, then straight up out of the food: no flick, the halves left touching."""
    phases = {p.name: p for p in plan.phases}
    stroke, flick = phases["cut"], phases["flick"]
    n = flick.n
    up = np.linspace(0.0, 0.05, n)[:, None] * np.array([0.0, 0.0, 1.0])
    lift = dataclasses.replace(flick, name="lift", tip_pos_m=stroke.tip_pos_m[-1] + up,
                               tip_quat=np.tile(stroke.tip_quat[-1], (n, 1)),
                               pitch_rad=np.full(n, stroke.pitch_rad[-1]), roll_rad=np.full(n, stroke.roll_rad[-1]),
                               plate_press_m=None)
    upto = [p.name for p in plan.phases].index("cut") + 1
    return dataclasses.replace(plan, phases=plan.phases[:upto] + (lift,))


def _then(plan: skills.SkillPlan, after: skills.SkillPlan, gap_s: float = 0.05) -> skills.SkillPlan:
    """One plan: ``plan``'s phases, then, gap_s later, ``after``'s (renamed so no name repeats)."""
    first, second = concatenate([plan, after], gap_s=gap_s)
    renamed = tuple(dataclasses.replace(p, name=f"then_{p.name}") for p in second.phases)
    return dataclasses.replace(first, phases=first.phases + renamed)


@pytest.mark.slow
def test_the_rest_of_a_cut_block_left_alone_stays_at_rest():
    """The crack neither adds energy nor pulls: after the plan, a further second of settling
    leaves the half by the crack still and where it was, and nothing speeds up. (An affine field
    summed over one side of a crack reads a uniform motion as a velocity gradient, which feeds
    back.)"""
    item = _block("tofu")
    cut = skills.get("cut").for_food(item, PLATE)
    s, body, x0, after, x1 = _simulate("tofu", cut.plan(item, PLATE))
    s.run(1.0)
    x2, v2 = s.positions(body), s.velocities(body)
    side = _sides(cut, x0, s.dx / 2.0 ** (1 / 3))
    assert np.abs(v2[side == 2]).max() < 0.005, np.abs(v2[side == 2]).max()
    assert np.linalg.norm(x2[side == 2].mean(axis=0) - x1[side == 2].mean(axis=0)) < 1e-3
    assert np.abs(v2).max() < 0.05, np.abs(v2).max()


@pytest.mark.slow
def test_a_cut_piece_pushed_back_does_not_pass_into_the_rest():
    """Cut, lift the blade straight out, then push the piece back against the rest: the two
    sides' grid fields meet in contact, so the piece shoves the rest along instead of passing
    into it."""
    item = _block("jello")
    cut = skills.get("cut").for_food(item, PLATE)
    L, W, H = BLOCK
    p = np.asarray(cut.point_xy)
    n = np.array([math.cos(cut.line_angle_rad + math.pi / 2), math.sin(cut.line_angle_rad + math.pi / 2)])
    toward_rest = n if n @ -p > 0 else -n  # the rest holds the block's centroid (the origin)
    assert abs(toward_rest[0]) > 0.99  # the cut is across the block's long (x) axis
    far = -L / 2 if toward_rest[0] > 0 else L / 2
    piece = skills.FoodItem("jello", ((far + p[0]) / 2, 0.0, 0.0), extent_m=(abs(p[0] - far), W), height_m=H,
                            volume_m3=abs(p[0] - far) * W * H, bite_sized=True)
    push_name = "push_pos_x" if toward_rest[0] > 0 else "push_neg_x"
    push = skills.get(push_name).for_food(piece, PLATE).plan(piece, PLATE)
    approach, stroke = push.phases[0], push.phases[1]
    travel = np.abs(stroke.tip_pos_m[:, 0] - stroke.tip_pos_m[0, 0])
    keep = int(np.searchsorted(travel, 0.03)) + 1  # 30 mm of the push: into the rest, not to the rim
    short = dataclasses.replace(stroke, **{f: getattr(stroke, f)[:keep] for f in
                                           ("t_s", "tip_pos_m", "tip_quat", "pitch_rad", "roll_rad")})
    plan = _then(_stroke_then_lift(cut.plan(item, PLATE)), dataclasses.replace(push, phases=(approach, short)))
    s, body, x0, after, x1 = _simulate("jello", plan)
    spacing = s.dx / 2.0 ** (1 / 3)
    side = _sides(cut, x0, spacing)
    d0 = (x0[:, :2] - p) @ toward_rest  # > 0 on the rest's side
    d1 = (x1[:, :2] - p) @ toward_rest
    shove = float(np.min(d1[side == 2]) - np.min(d0[side == 2]))
    assert shove > 0.5 * s.dx, shove  # the rest was pushed along (its near face moved)
    # the piece's leading particles stay behind the rest's nearest ones (the labelled particles
    # start at least a spacing from the plane on either side)
    overlap = float(np.max(d1[side == 1]) - np.min(d1[side == 2]))
    assert overlap < 0.0, overlap


WIDE = (0.075, 0.05, 0.018)  # wider than the tines reach: no stroke across it parts anything


@pytest.mark.slow
@pytest.mark.parametrize("food", ["jello", "tofu"])
def test_a_block_wider_than_the_blade_has_a_bite_sized_corner_cut_off(food):
    from perception import classifiers

    item = _block(food, WIDE)
    cut = skills.get("cut").for_food(item, PLATE)
    assert item.extent_m[1] > skills.pre_acquisition.CUT_CHORD_MAX_M
    s, body, x0, after, x1 = _simulate(food, cut.plan(item, PLATE), block=WIDE)
    ok, info = _separated(s, cut, x0, x1)
    assert ok, info
    blob = _blobs(x1, s.lower, s.dx)
    vol = float(np.sum(blob == info["piece_blob"])) / len(x1) * float(np.prod(WIDE))
    leg = skills.pre_acquisition.CUT_CORNER_CHORD_M / math.sqrt(2)
    planned = leg * leg / 2 * WIDE[2]  # the corner's right isosceles triangle
    assert 0.6 * planned < vol < 1.5 * planned, (vol, planned)
    assert classifiers.bite_sized(vol, leg * math.sqrt(2)), vol
    assert len(x1) == len(x0) and np.all(np.isfinite(x1)) and x1[:, 2].min() > -1e-3
