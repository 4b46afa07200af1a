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
