"""perception.sim2real: rendering simulated particles back into an Observation."""
import numpy as np
import pytest

import perception
from perception import Instance, SceneState, real2sim, sim2real, sim2real_camera
from perception.synthetic import Box, analytic_plate
from skills import Plate


@pytest.fixture(scope="module")
def real():
    obs, masks = analytic_plate([Box("jello", (0.0, 0.0), (0.04, 0.03), 0.02, 0.2)], 320, 240)
    return obs, masks, real2sim(obs, [Instance(masks[0], "jello")])


def test_scene_content_renders_like_the_real_image(real):
    obs, masks, content = real
    sim = sim2real(content, sim2real_camera(obs))
    assert isinstance(sim, perception.Observation)
    assert sim.rgb.shape == obs.rgb.shape and np.allclose(sim.K, obs.K) and np.allclose(sim.camera_pose, obs.camera_pose)
    top = masks[0] & sim.valid
    assert top.sum() > 0.9 * masks[0].sum()
    assert np.median(np.abs(sim.depth[top] - obs.depth[top])) < 2e-3
    # the texture transfer: the food keeps the colours of its pixels
    assert np.abs(sim.rgb[top].astype(int) - obs.rgb[top].astype(int)).mean() < 3
    assert [i.label for i in perception.segment(sim)] == ["jello"]


def test_an_mpm_scene_and_a_plate_offset(real):
    import mpm

    obs, masks, content = real
    c = np.array([0.45, 0.0, 0.008])  # the Gen3 plate centre in its base frame
    scene = mpm.Scene(lower=c - [0.15, 0.15, 0.03], upper=c + [0.15, 0.15, 0.08], dx=0.004)
    scene.add_plate(Plate(), center=tuple(c))
    content.add_to(scene, center_m=c)
    sim = sim2real(scene, sim2real_camera(obs, plate_center_m=c))
    assert np.allclose(sim.camera_pose, obs.camera_pose)  # reported in the plate frame
    assert (masks[0] & sim.valid).sum() > 0.9 * masks[0].sum()


def test_scene_state_and_a_generator(real):
    obs, masks, content = real
    ic = content.items[0]
    state = SceneState(ic.positions_m, ic.colors, ic.particle_volume_m3, Plate())
    seen = {}

    def fake_controlnet(rgb, depth, labels):
        seen["labels"], seen["depth_max"] = labels, float(depth.max())
        return 255 - rgb

    plain = sim2real(state, sim2real_camera(obs))
    painted = sim2real(state, sim2real_camera(obs), generator=fake_controlnet, labels=("jello",))
    assert np.array_equal(painted.rgb, 255 - plain.rgb) and np.array_equal(painted.depth, plain.depth)
    assert seen["labels"] == ("jello",) and seen["depth_max"] > 0


def test_a_render_says_what_spacing_its_particles_had(real):
    obs, _, content = real
    sim = sim2real(content, sim2real_camera(obs))
    assert sim.particle_spacing_m == pytest.approx(np.cbrt(content.items[0].particle_volume_m3), rel=1e-6)
    assert obs.particle_spacing_m is None  # a camera frame
    assert sim.with_depth(sim.depth).particle_spacing_m == sim.particle_spacing_m
    with pytest.raises(perception.ObservationError, match="particle_spacing_m = -0.001 must be a spacing"):
        perception.Observation(obs.rgb, obs.depth, obs.K, obs.camera_pose, -0.001)


def test_rendered_prototypes_keep_the_colour_and_lose_the_fine_texture():
    from perception.foodclass import palette_prototypes
    from perception.sim2real import rendered_prototypes

    px = round(0.43 / 615.0, 5)
    cam, coarse, fine = palette_prototypes(px), rendered_prototypes(px, 0.0048), rendered_prototypes(px, 0.0012)
    k = {f: i for i, f in enumerate(cam.labels)}
    assert coarse.labels == cam.labels
    # the particles carry their pixels' colours: mean Lab stays within the colour scale
    assert np.abs(coarse.means[:, :3] - cam.means[:, :3]).max() < 3.0
    # splats ~7 px across low-pass the texture: rice, cake and oatmeal lose a fifth or more
    for food in ("rice", "red_velvet_cake", "oatmeal"):
        assert coarse.means[k[food], 3] < 0.8 * cam.means[k[food], 3]
        assert coarse.means[k[food], 3] < fine.means[k[food], 3]  # denser particles keep more


def test_a_small_item_beside_a_large_one_is_found_again_in_its_render():
    # plate_02: an oatmeal mound (11 cm^3) touching a 300 cm^3 avocado serving. Rendered from
    # fast-quality particles (~5 mm apart) the splats bridge the gap, and the oatmeal, texture
    # smoothed, was taken for a fragment of the avocado (253 px of its 1,278 were left).
    from perception import synthetic
    from repeat_feeding.simulate import QUALITY, Quality, SimItem, render_items

    obs, gt = synthetic.load_plate("plate_02")
    q = QUALITY[Quality.FAST]
    content = real2sim(obs, perception.segment(obs), plate=gt.plate, dx_m=q.dx_m, particles_per_cell=q.particles_per_cell)
    items = [SimItem.from_content(c) for c in content.items]
    sim = render_items(np.concatenate([s.positions_m for s in items]), items, sim2real_camera(obs), gt.plate)
    before = next(it for it in content.food_items if it.food_class == "oatmeal")
    again = [it for it in real2sim(sim, perception.segment(sim), plate=gt.plate, make_particles=False).food_items
             if it.food_class == "oatmeal" and np.linalg.norm(it.xy - before.xy) < 0.04]
    best = max(again, key=lambda it: it.volume_m3)
    assert best.volume_m3 > 0.6 * before.volume_m3
    assert (best.bite_sized, best.environment) == (before.bite_sized, before.environment)


def _fast_items(name):
    from perception import synthetic
    from repeat_feeding.simulate import QUALITY, Quality, SimItem

    obs, gt = synthetic.load_plate(name)
    q = QUALITY[Quality.FAST]
    content = real2sim(obs, perception.segment(obs), plate=gt.plate, dx_m=q.dx_m, particles_per_cell=q.particles_per_cell)
    return obs, gt, [SimItem.from_content(c) for c in content.items]


def test_a_simulated_outcome_is_segmented_by_the_item_each_pixel_shows():
    # A 3-5 cm^3 corner of a jello block, moved 2 cm off it: at fast quality it is ~30 splats.
    # The outcome's instances come from which item's particles each pixel shows, so the piece
    # is an item of jello (whatever its few splats' colours average to), bite-sized, and the
    # rest of the block is another; particles flung off the plate make no instance.
    from perception.outcome import outcome_instances
    from repeat_feeding.simulate import render_outcome

    obs, gt, items = _fast_items("plate_10")
    k = next(i for i, s in enumerate(items) if s.item.food_class == "jello")
    x = items[k].positions_m.copy()
    others = np.concatenate([s.positions_m[:, :2] for i, s in enumerate(items) if i != k])

    def cut_towards(a):  # the 3 % of the block furthest along a, moved 2 cm further
        d = np.array([np.cos(a), np.sin(a)])
        along = (x[:, :2] - x[:, :2].mean(0)) @ d
        piece = along > np.quantile(along, 0.97)
        to = x[piece, :2] + 0.02 * d
        room = min(gt.plate.radius_m - np.hypot(to[:, 0], to[:, 1]).max(),
                   np.min(np.linalg.norm(others[:, None] - to[None], axis=2)))
        return room, piece, d

    room, piece, d = max((cut_towards(a) for a in np.linspace(0, 2 * np.pi, 24, endpoint=False)), key=lambda t: t[0])
    assert room > 0.008  # the piece lands on free plate
    x[piece, :2] += 0.02 * d
    flung = np.array([[0.2, 0.0, 0.01]] * 5)  # beyond the rim
    moved = [s.positions_m for s in items]
    moved[k] = np.concatenate([x, flung])
    cols = [s.colors if i != k else np.concatenate([s.colors, s.colors[:5]]) for i, s in enumerate(items)]
    items = [s if i != k else type(s)(s.item, moved[k], cols[k], s.preset, s.particle_volume_m3) for i, s in enumerate(items)]
    sim, item_map = render_outcome(np.concatenate(moved), items, sim2real_camera(obs), gt.plate)
    assert item_map.shape == sim.depth.shape and set(np.unique(item_map)) == {-1, *range(len(items))}
    xy = sim.points_plate()[..., :2]
    inst, owner = outcome_instances(item_map, [s.item.food_class for s in items], np.hypot(xy[..., 0], xy[..., 1]) <= gt.plate.radius_m)
    assert all(i.label == items[o].item.food_class for i, o in zip(inst, owner, strict=True))
    mine = [i for i, o in zip(inst, owner, strict=True) if o == k]
    assert len(mine) == 2 and all(i.label == "jello" and i.source == "sim_item_map" for i in mine)
    seen = real2sim(sim, mine, plate=gt.plate, make_particles=False).food_items
    rest, bit = sorted(seen, key=lambda it: -it.volume_m3)
    assert bit.bite_sized and not rest.bite_sized
    true_piece = piece.sum() * items[k].particle_volume_m3
    assert 0.5 * true_piece < bit.volume_m3 < 3.0 * true_piece
    assert np.linalg.norm(bit.xy - x[piece, :2].mean(0)) < 0.006
    # without the plate mask the flung particles are an instance of their own, off the plate
    assert len([o for o in outcome_instances(item_map, [s.item.food_class for s in items])[1] if o == k]) >= 2
