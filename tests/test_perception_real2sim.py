"""perception.real2sim: food items, classifiers, template meshes and particles."""
import math

import numpy as np
import pytest

import perception
from perception import Instance, Real2SimError, classifiers, real2sim, segment, synthetic
from perception.footprint import min_area_rect
from perception.mesh import heightfield_mesh, remove_diagonal_touches
from perception.palette import APPEARANCE
from perception.synthetic import Box, analytic_plate


def one(boxes, **kw):
    obs, masks = analytic_plate(boxes, 640, 480)
    inst = [Instance(m, b.food) for m, b in zip(masks, boxes, strict=True)]
    return obs, inst, real2sim(obs, inst, **kw)


def test_box_geometry_volume_and_axis():
    box = Box("tofu", (0.02, -0.01), (0.05, 0.03), 0.02, 0.3)
    _, _, c = one([box], make_particles=False)
    it = c.items[0].item
    assert it.food_class == "tofu"
    assert math.hypot(it.centroid_m[0] - 0.02, it.centroid_m[1] + 0.01) < 1.5e-3
    assert it.extent_m[0] == pytest.approx(0.05, abs=2e-3) and it.extent_m[1] == pytest.approx(0.03, abs=2e-3)
    assert it.major_axis_rad == pytest.approx(0.3, abs=math.radians(3))
    assert it.height_m == pytest.approx(0.02, abs=1e-3)
    assert it.volume_m3 == pytest.approx(0.05 * 0.03 * 0.02, rel=0.08)
    assert it.volume_m3 == pytest.approx(it.height_m * np.sum(c.items[0].footprint) * c.grid.cell_m**2)


@pytest.mark.parametrize("boxes, envs", [
    ([Box("tofu", (0.0, 0.0), (0.03, 0.03), 0.02)], ["isolated"]),
    ([Box("tofu", (0.09, 0.0), (0.03, 0.03), 0.02)], ["wall"]),  # 5 mm from the rim
    ([Box("tofu", (-0.02, 0.0), (0.03, 0.03), 0.02), Box("jello", (0.0175, 0.0), (0.04, 0.03), 0.02)], ["wall", "wall"]),
    ([Box("tofu", (-0.035, 0.0), (0.03, 0.03), 0.02), Box("jello", (0.03, 0.0), (0.03, 0.03), 0.02)], ["isolated", "isolated"]),
])
def test_environment_rim_and_neighbours(boxes, envs):
    _, _, c = one(boxes, make_particles=False)
    assert [i.environment for i in c.food_items] == envs


def test_a_crumb_is_not_a_wall_for_its_neighbour():
    # a 0.3 cm^3 crumb 5 mm from a tofu block does not make the block's environment a wall (a
    # push carries a crumb along); a 2 cm^3 piece at the same place does; the crumb itself sits
    # by a real piece, so it is at a wall
    crumb = [Box("tofu", (0.0, 0.0), (0.03, 0.03), 0.02), Box("jello", (0.0275, 0.0), (0.008, 0.008), 0.005)]
    piece = [Box("tofu", (0.0, 0.0), (0.03, 0.03), 0.02), Box("jello", (0.0275, 0.0), (0.015, 0.015), 0.01)]
    (_, _, c1), (_, _, c2) = one(crumb, make_particles=False), one(piece, make_particles=False)
    assert c1.food_items[1].volume_m3 < classifiers.BITE_MIN_M3 < c2.food_items[1].volume_m3
    assert [i.environment for i in c1.food_items] == ["isolated", "wall"]
    assert [i.environment for i in c2.food_items] == ["wall", "wall"]
    assert not classifiers.can_be_a_wall(0.99e-6) and classifiers.can_be_a_wall(1.0e-6)


def test_bite_size_band():
    _, _, c = one([Box("tofu", (-0.04, 0.0), (0.02, 0.02), 0.015), Box("jello", (0.04, 0.0), (0.06, 0.05), 0.02)],
                  make_particles=False)
    assert [i.bite_sized for i in c.food_items] == [True, False]
    assert classifiers.bite_sized(1.0e-6, 0.03) and not classifiers.bite_sized(0.9e-6, 0.03)
    assert classifiers.bite_sized(2.0e-5, 0.053) and not classifiers.bite_sized(2.0e-5, 0.054)
    assert not classifiers.bite_sized(float("nan"), 0.03) and not classifiers.bite_sized(5e-6, float("inf"))
    assert classifiers.environment(0.02, 0.0101) == "isolated" and classifiers.environment(0.02, 0.01) == "wall"


def test_flair_maximum_is_its_85_px_cut_length_at_its_observation_pose():
    # 85 px at the 0.58 m plate depth FLAIR requires, D435 colour 1280 x 720 (69.4 deg HFOV)
    assert classifiers.BITE_MAX_LENGTH_M == pytest.approx(85 * 0.58 / 924.3, rel=1e-3)
    assert 0.052 < classifiers.BITE_MAX_LENGTH_M < 0.055


def test_a_long_thin_piece_is_not_a_bite_though_its_volume_is():
    # a 7 cm banana trunk holds only ~12 cm^3, a bite's volume, but FLAIR would cut it;
    # a 4.5 cm piece of the same section is left whole
    _, _, c = one([Box("banana", (-0.04, 0.0), (0.07, 0.013), 0.013), Box("banana", (0.04, 0.0), (0.045, 0.013), 0.013)],
                  make_particles=False)
    trunk, piece = c.food_items
    assert 8e-6 < trunk.volume_m3 < 1.6e-5 and trunk.extent_m[0] > classifiers.BITE_MAX_LENGTH_M
    assert [trunk.bite_sized, piece.bite_sized] == [False, True]


def test_template_mesh_is_watertight_and_particles_carry_the_pixel_colours():
    _, _, c = one([Box("avocado", (0.0, 0.0), (0.04, 0.03), 0.02, 0.5)], dx_m=0.004)
    ic = c.items[0]
    assert ic.mesh.is_watertight and ic.mesh.is_winding_consistent
    assert ic.mesh.volume == pytest.approx(ic.item.volume_m3, rel=0.02)
    import mpm

    spacing = 0.004 / mpm.foods.get("avocado").particles_per_cell ** (1 / 3)
    assert len(ic.positions_m) == pytest.approx(ic.mesh.volume / spacing**3, rel=0.15)
    assert ic.particle_volume_m3 * len(ic.positions_m) == pytest.approx(ic.mesh.volume)
    assert ic.positions_m[:, 2].min() >= 0 and ic.positions_m[:, 2].max() <= 0.0205
    assert np.allclose(ic.colors.mean(axis=0), APPEARANCE["avocado"].base, atol=0.02)


def test_depth_holes_are_filled_and_counted():
    obs, masks = analytic_plate([Box("tofu", (0.0, 0.0), (0.05, 0.04), 0.02)], 640, 480)
    ys, xs = np.nonzero(masks[0])
    cy, cx = int(ys.mean()), int(xs.mean())
    d = obs.depth.copy()
    d[cy - 2:cy + 3, cx - 2:cx + 3] = 0.0
    c = real2sim(obs.with_depth(d), [Instance(masks[0], "tofu")], make_particles=False)
    q = c.items[0].quality
    assert q.depth_holes == 25 and q.hole_fraction == pytest.approx(25 / masks[0].sum())
    assert c.items[0].item.height_m == pytest.approx(0.02, abs=1e-3)


def test_single_pixel_instance():
    obs, masks = analytic_plate([Box("tofu", (0.0, 0.0), (0.05, 0.04), 0.02)], 640, 480)
    ys, xs = np.nonzero(masks[0])
    m = np.zeros_like(masks[0])
    m[int(ys.mean()), int(xs.mean())] = True
    c = real2sim(obs, [Instance(m, "tofu")])
    ic = c.items[0]
    assert ic.quality.single_pixel and ic.quality.cells == 1
    assert ic.item.extent_m == pytest.approx((c.grid.cell_m, c.grid.cell_m))
    assert len(ic.positions_m) >= 1 and ic.mesh.is_watertight


def test_bad_instances():
    obs, masks = analytic_plate([Box("tofu", (0.0, 0.0), (0.05, 0.04), 0.02)], 160, 120)
    with pytest.raises(Real2SimError, match="label 'cheese', not a food class"):
        real2sim(obs, [Instance(masks[0], "cheese")])
    with pytest.raises(Real2SimError, match="empty mask"):
        real2sim(obs, [Instance(np.zeros_like(masks[0]), "tofu")])
    with pytest.raises(Real2SimError, match="mask is"):
        real2sim(obs, [Instance(np.zeros((3, 3), bool), "tofu")])
    with pytest.raises(Real2SimError, match="no valid depth"):
        real2sim(obs.with_depth(np.where(masks[0], 0.0, obs.depth).astype(np.float32)), [Instance(masks[0], "tofu")])
    with pytest.raises(Real2SimError, match="unknown real2sim options"):
        real2sim(obs, [], dx=0.003)
    assert real2sim(obs, []).items == ()


def test_scene_content_goes_into_an_mpm_scene_without_building_it():
    import mpm

    _, _, c = one([Box("mac_and_cheese", (0.0, 0.0), (0.03, 0.03), 0.015)])
    lo, hi = c.bounds(0.03)
    scene = mpm.Scene(lower=lo, upper=hi + [0, 0, 0.02], dx=c.dx_m)
    bodies = c.add_to(scene)
    assert scene.n_particles == c.n_particles == bodies[0].count
    assert np.allclose(scene.colors(bodies[0]), c.items[0].colors)
    assert len(scene.materials) == 2  # the composite keeps pasta and sauce


def test_fixed_plate_items_match_ground_truth():
    obs, gt = synthetic.load_plate("plate_07")
    c = perception.real2sim(obs, segment(obs), gt.plate, make_particles=False)
    for g in gt.items:
        it = min(c.food_items, key=lambda i: math.dist(i.centroid_m, g.centroid_m))
        assert math.dist(it.centroid_m, g.centroid_m) < 3e-3
        assert it.volume_m3 == pytest.approx(g.volume_m3, rel=0.15)
        assert (it.food_class, it.environment, it.bite_sized) == (g.food_class, g.environment, g.bite_sized)


def test_min_area_rect_angle_is_the_long_side_wrapped():
    u, v = np.meshgrid(np.linspace(-0.02, 0.02, 41), np.linspace(-0.005, 0.005, 11))
    for a in (0.3, 2.0, -1.2):
        xy = np.stack([u.ravel() * math.cos(a) - v.ravel() * math.sin(a), u.ravel() * math.sin(a) + v.ravel() * math.cos(a)], 1)
        r = min_area_rect(xy, 1e-3)
        want = math.pi / 2 - ((math.pi / 2 - a) % math.pi)
        assert r.angle_rad == pytest.approx(want, abs=1e-3)
        assert (r.length_m, r.width_m) == pytest.approx((0.041, 0.011), abs=1e-4)


def test_diagonal_touches_are_removed_so_the_mesh_closes():
    fp = np.zeros((6, 6), bool)
    fp[1:3, 1:3] = True
    fp[3:5, 3:5] = True  # touches the first square only at a corner
    fixed = remove_diagonal_touches(fp)
    assert fixed.sum() == fp.sum() + 1
    mesh = heightfield_mesh(np.full(fp.shape, 0.01), fixed, (0.0, 0.0), 0.001)
    assert mesh.is_watertight and mesh.volume == pytest.approx(fixed.sum() * 1e-6 * 0.01)


def test_an_item_cut_by_the_image_border_is_flagged():
    obs, masks = analytic_plate([Box("avocado", (0.07, 0.0), (0.03, 0.03), 0.015)], 320, 240, eye_m=(-0.08, 0.0, 0.40))
    c = real2sim(obs, segment(obs), make_particles=False)
    assert len(c.items) == 1 and c.items[0].quality.touches_border
    assert c.items[0].item.extent_m[1] < 0.025  # the 30 mm side across the border is cut: only what is seen


def test_an_instance_off_the_plate_is_refused():
    obs, _ = analytic_plate([], 320, 240, eye_m=(-0.15, 0.0, 0.40))
    m = np.zeros((240, 320), bool)
    m[230:235, 150:155] = True  # the bottom of the image sees the table 30 cm from the plate centre
    with pytest.raises(Real2SimError, match="lies outside the plate"):
        real2sim(obs, [Instance(m, "rice")], make_particles=False)
