"""The REPeat loop end to end, with real physics, on hand-made plates.

Nothing here is stubbed: ``run_plate`` segments a rendered RGB-D frame (perception.segment),
reconstructs the item (real2sim), predicts with the feature prior, simulates the candidates
in MPM (quality "fast", CPU), renders each outcome (Sim2Real), re-segments and re-predicts it,
decides, and validates every chosen skill on the Kinova. The plates are particles placed by
hand and drawn by perception.sim2real from the camera of the synthetic plates (D435
intrinsics at 320 x 240), on the robots' plate (radius 0.11 m, rim 0.02 m). Decision-rule
versions of these cases, with fake candidates, are in test_decision.py.
"""
import numpy as np
import pytest

import mpm
import perception
import skills
from perception.observation import D435_K, D435_SIZE
from perception.palette import texture
from perception.sim2real import SceneState, sim2real
from repeat_feeding.pipeline import LoopConfig, run_plate
from skills.geometry import quat_from_matrix

pytestmark = pytest.mark.slow

PLATE = skills.Plate(0.11, 0.02)
WIDTH, HEIGHT = 320, 240  # half the D435's 640 x 480 each way: a quarter of the pixels, still segments
SPACING_M = 1e-3  # lattice of the hand-made particles (1.4 px apart at the plate)


def _camera():
    """The synthetic plates' camera (perception.synthetic.make_plate) at WIDTH x HEIGHT:
    (mpm.Camera, K (3, 3), T_plate_camera (4, 4))."""
    s, t = WIDTH / D435_SIZE[0], HEIGHT / D435_SIZE[1]
    K = D435_K.copy()
    K[0, 0], K[1, 1] = K[0, 0] * s, K[1, 1] * t
    K[0, 2], K[1, 2] = (K[0, 2] + 0.5) * s - 0.5, (K[1, 2] + 0.5) * t - 0.5
    T = perception.synthetic.camera_pose()
    cam = mpm.Camera(WIDTH, HEIGHT, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                     tuple(float(v) for v in T[:3, 3]), tuple(float(v) for v in quat_from_matrix(T[:3, :3])))
    return cam, K, T


def _lattice(lo, hi) -> np.ndarray:
    axes = [np.arange(a + SPACING_M / 2, b, SPACING_M) for a, b in zip(lo, hi, strict=True)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def _observe(food: str, pos: np.ndarray, **texture_kw) -> perception.Observation:
    """Paint the particles with the food's palette texture (by their xy cell, as the synthetic
    plates do) and render them on PLATE; the observation's pose is in the plate frame."""
    lo = pos[:, :2].min(0)
    ij = np.floor((pos[:, :2] - lo) / SPACING_M).astype(int)
    if "center_m" in texture_kw:
        texture_kw = {"center_cell": tuple((np.asarray(texture_kw.pop("center_m")) - lo) / SPACING_M),
                      "radius_cells": texture_kw.pop("radius_m") / SPACING_M}
    tex = texture(food, tuple(ij.max(0) + 1), np.random.default_rng(0), SPACING_M, **texture_kw)
    col = np.clip(tex[ij[:, 0], ij[:, 1]], 0.0, 1.0)
    cam, K, T = _camera()
    o = sim2real(SceneState(pos, col, SPACING_M**3, PLATE), cam)
    return perception.Observation(o.rgb, o.depth, K, T)


def _rice_mound(xy, radius_m: float, height_m: float) -> np.ndarray:
    """A solid half-ellipsoid dome of particles on the plate, m."""
    g = _lattice((xy[0] - radius_m, xy[1] - radius_m, 0.0), (xy[0] + radius_m, xy[1] + radius_m, height_m))
    r = np.hypot(g[:, 0] - xy[0], g[:, 1] - xy[1]) / radius_m
    return g[(r <= 1.0) & (g[:, 2] <= height_m * np.sqrt(np.clip(1.0 - r * r, 0.0, 1.0)))]


def _slice_on_its_side(xy, radius_m: float, thickness_m: float) -> np.ndarray:
    """A disc standing on its rim (face normal +-y, plane x-z), like test_mpm_fork's flip test."""
    g = _lattice((xy[0] - radius_m, xy[1] - thickness_m / 2, 0.0),
                 (xy[0] + radius_m, xy[1] + thickness_m / 2, 2 * radius_m))
    return g[np.hypot(g[:, 0] - xy[0], g[:, 2] - radius_m) <= radius_m]


def _target_particles(r, action: str) -> np.ndarray:
    o = r.outcomes[action]
    return o.positions_m[o.item_slices[r.item.item_id]]


def _assert_chosen_skills_validated(res) -> None:
    (item,) = res.to_dict()["items"]
    for step in item["steps"]:
        v = step["validation"]
        assert v is not None and v["feasible"], (step["skill"], v)


def test_push_toward_the_wall_wins_for_an_isolated_rice_mound():
    """A 3 cm rice mound 3.5 cm from the rim (isolated: scoop 0.45 in the prior, < 0.7).

    All six candidates are simulated. What the physics does (fast quality; the numbers are the
    feature prior's on each re-segmented outcome): the push toward the nearer rim (+x) carries
    the mound to the rim in one piece -> "wall", scoop 0.78. The pushes along +-y also bring it
    to the rim and the flip, sweeping toward the rim, shoves it there too (0.78 each, though
    the +-y pushes leave a trail of crumbs). The push away from the near rim (-x, 16 cm across
    the plate) scrapes over the mound (the tines ride 5 mm above the plate) and smears it into
    crumbs that lie within 10 mm of one another, so the crumb it re-finds also counts as "wall"
    (0.78): the prior has one number for rice at a wall and cannot tell a consolidated pile from
    a smear. Cut halves the mound into two isolated heaps (0.45, no gain). So several candidates
    tie at 0.78; the rule takes the first of equals in PRE_ACQUISITION_ACTIONS order, push_pos_x.
    That is why the test also checks the physics of that push: one piece, against the rim.
    """
    pos = _rice_mound((0.06, 0.0), radius_m=0.015, height_m=0.014)
    obs = _observe("rice", pos)
    res = run_plate(obs, LoopConfig(arch="cpu", quality="fast"), plate=PLATE)
    (r,) = res.items
    assert (r.item.food_class, r.item.environment) == ("rice", "isolated")
    d = r.decision
    assert d.simulated and len(d.candidates) == 6
    assert d.success_before == pytest.approx(0.45)
    assert [s.skill for s in d.steps] == ["push_pos_x", "scoop"], [(c.action, c.best) for c in d.candidates]
    pushed = r.outcome_items["push_pos_x"]
    assert pushed.environment == "wall"
    assert d.success_after == pytest.approx(0.78) and d.success_after > d.success_before
    # the physics behind "wall": the rice reached the rim (its outer 1 % within 1.5 cm of the
    # rim's inner face) and stayed one pile (one instance when the outcome is re-segmented)
    p = _target_particles(r, "push_pos_x")
    assert np.percentile(np.hypot(p[:, 0], p[:, 1]), 99) > PLATE.radius_m - 0.015
    assert p[:, 0].mean() > pos[:, 0].mean() + 0.015
    o = r.outcomes["push_pos_x"]
    assert len(perception.segment(perception.Observation(o.rgb, o.depth, obs.K, obs.camera_pose))) == 1
    cut = next(c for c in d.candidates if c.action == "cut")
    assert cut.best == pytest.approx(0.45)  # halving the mound leaves two isolated heaps: no gain
    _assert_chosen_skills_validated(res)


def test_flip_wins_for_a_banana_slice_on_its_side():
    """A banana slice (3 cm across, 1 cm thick) standing on its rim in the middle of the plate:
    on its side and isolated, skewer 0.30 and scoop 0.40 in the prior.

    Candidates: the push in the slice's plane toward -x and flip. With all six, flip does not
    win, and not by a fault. A push across the slice's face tips it over against the rim (here
    +y does; -y leaves it standing at the rim, and from other places on the plate both tip it):
    leaning on the rim it is no longer taller than 1.2 x its width, so real2sim calls it flat,
    and flat at a wall is skewer 0.82, above the flip's flat and isolated 0.80 (the prior rates
    a wall +0.02 for a flat slice). Cut halves it into two half-slices that fall flat: 0.82 here,
    where they lie within 10 mm of each other, 0.80 at the other places tried (a tie, which cut
    wins by coming first). Those candidates lay the slice down as well, so comparing them with
    flip asks nothing about orientation. Since pushes carry the food all the way into the rim
    (the F/T stop ends them there), the in-plane push toward +x presses the slice against the
    rim until it tips over as well (0.82). The one toward -x moves it to the rim still standing
    (on its side at a wall: scoop 0.55): against it flip has to win by turning the slice over,
    and the physics has to show that it does.
    """
    pos = _slice_on_its_side((0.0, 0.0), radius_m=0.015, thickness_m=0.01)
    obs = _observe("banana", pos, center_m=(0.0, 0.0), radius_m=0.015)
    res = run_plate(obs, LoopConfig(arch="cpu", quality="fast", candidates=("push_neg_x", "flip")),
                    plate=PLATE)
    (r,) = res.items
    assert (r.item.food_class, r.item.environment, r.item.bite_sized) == ("banana", "isolated", True)
    assert r.item.resting == "on_side"  # height > 1.2 x width: else the prior would not care
    d = r.decision
    assert d.simulated and d.success_before == pytest.approx(0.40)
    assert [s.skill for s in d.steps] == ["flip", "skewer"], [(c.action, c.best) for c in d.candidates]
    assert r.outcome_items["flip"].resting == "flat"
    assert d.success_after == pytest.approx(0.80) and d.success_after > d.success_before
    for push in ("push_neg_x",):  # at the rim, still standing
        assert (r.outcome_items[push].environment, r.outcome_items[push].resting) == ("wall", "on_side")

    def thinnest_axis(p):
        c = p - p.mean(0)
        return np.linalg.eigh(c.T @ c)[1][:, 0]

    # the particles agree with the re-segmented images: after the flip the slice's thin axis is
    # vertical (it lies on a face), after a push it is still horizontal (it stands)
    assert abs(thinnest_axis(_target_particles(r, "flip"))[2]) > 0.9
    assert abs(thinnest_axis(_target_particles(r, "push_neg_x"))[2]) < 0.3
    _assert_chosen_skills_validated(res)


def test_a_flip_that_leaves_a_block_whole_does_not_win():
    # plate_01: a 400 cm^3 red velvet cake slab at the rim. The flip only tilts and shifts it; a
    # depth step in the rendered outcome split off a 7 x 13 mm patch as tall as the slab
    # (1.6 cm^3, "bite-sized"), which used to be taken for the item: 0.42 -> 0.78. The patch is
    # part of the slab's surface, and the slab is no more acquirable than before.
    obs, _ = perception.synthetic.load_plate("plate_01")
    res = run_plate(obs, LoopConfig(arch="cpu", candidates=("flip",)))
    cake = next(r for r in res.items if r.item.food_class == "red_velvet_cake")
    assert cake.decision.simulated and "flip" in cake.outcome_items
    seen = cake.outcome_items["flip"]
    assert not seen.bite_sized and seen.volume_m3 > 1e-4  # the slab itself, found again
    assert cake.decision.success_after <= cake.decision.success_before + 0.05


def _block(xy, size_m) -> np.ndarray:
    L, W, H = size_m
    return _lattice((xy[0] - L / 2, xy[1] - W / 2, 0.0), (xy[0] + L / 2, xy[1] + W / 2, H))


@pytest.mark.parametrize("food,size_m", [("jello", (0.06, 0.03, 0.02)), ("banana", (0.06, 0.03, 0.02))])
def test_cut_wins_for_a_block_too_large_for_a_bite(food, size_m):
    """A 6 cm long jello block, and a banana trunk of the same size, in the middle of the plate:
    too long for a bite (FLAIR cuts anything longer than 53 mm), so the prior gives them skewer
    0.35 / 0.40. (A 3 cm tall trunk is not covered yet: the MPM unit experiment splits it, but in
    the loop its pieces were thrown apart; see the README's status.)
    The cut, simulated at the loop's resolution, flicks a bite-sized piece clear of the rest;
    re-segmented, the outcome holds two items of the food, the piece bite-sized and isolated,
    and the re-prediction is the piece's. A push along the block (the other candidate here)
    only moves it to the rim whole."""
    pos = _block((0.0, 0.0), size_m)
    obs = _observe(food, pos)
    res = run_plate(obs, LoopConfig(arch="cpu", quality="fast", candidates=("push_pos_x", "cut")), plate=PLATE)
    (r,) = res.items
    assert (r.item.food_class, r.item.bite_sized) == (food, False)
    d = r.decision
    assert d.simulated and d.success_before < 0.5
    assert [s.skill for s in d.steps][0] == "cut", [(c.action, c.best) for c in d.candidates]
    piece = r.outcome_items["cut"]
    assert piece.bite_sized and piece.food_class == food
    assert d.success_after > d.success_before + 0.2
    o = r.outcomes["cut"]
    seen = perception.segment(perception.Observation(o.rgb, o.depth, obs.K, obs.camera_pose, o.particle_spacing_m))
    assert sum(i.label == food for i in seen) == 2, [i.label for i in seen]
    push = next(c for c in d.candidates if c.action == "push_pos_x")
    assert push.best < d.success_after
    _assert_chosen_skills_validated(res)
