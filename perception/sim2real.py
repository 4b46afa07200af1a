"""Sim2Real: an RGB-D observation of a simulated plate, rendered from its particles.

    obs_sim = perception.sim2real(scene, perception.sim2real_camera(obs_real))

The particles carry the colours Real2Sim took from the real image, so the rendered image shows
the real food's own texture moved by the simulation: a texture transfer that cannot invent
food that is not there. The renderer is ``mpm.render`` (particle splatting, no GL), the same one
that draws the synthetic plates. A depth-conditioned generative model (ControlNet in the paper)
can repaint the result through :class:`perception.adapters.controlnet.ControlNetRenderer`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from skills import Plate

from .observation import Observation


@dataclass(frozen=True, eq=False)
class SceneState:
    """Particles of a simulated plate, without the simulator.

    Attributes:
        positions_m: (N, 3) particle positions in the scene frame, m.
        colors: (N, 3) RGB in [0, 1].
        particle_volume_m3: rest volume per particle (sets the splat size), m^3.
        plate: the plate, or None; plate_center_m: where its frame sits in the scene frame, m.
    """

    positions_m: np.ndarray
    colors: np.ndarray
    particle_volume_m3: float
    plate: Plate | None = None
    plate_center_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


def _camera_quat(R: np.ndarray) -> tuple[float, float, float, float]:
    """(w, x, y, z) of a (3, 3) camera-to-scene rotation, as ``mpm.Camera`` takes it."""
    from skills.geometry import quat_from_matrix

    w, x, y, z = (float(v) for v in quat_from_matrix(R))
    return w, x, y, z


def sim2real_camera(observation: Observation, plate_center_m=(0.0, 0.0, 0.0)):
    """The ``mpm.Camera`` of a real observation, in a scene whose plate frame is at plate_center_m."""
    import mpm

    T = observation.T_plate_camera
    x, y, z = (float(v) for v in T[:3, 3] + np.asarray(plate_center_m, dtype=float))
    return mpm.Camera(observation.width, observation.height, observation.fx, observation.fy, observation.cx,
                      observation.cy, (x, y, z), _camera_quat(T[:3, :3]))


def _as_scene(state):
    """An unbuilt mpm.Scene holding the particles of a SceneState or a real2sim SceneContent."""
    import mpm

    from .content import SceneContent

    if isinstance(state, SceneContent):
        lo, hi = state.bounds(0.03)
        r = state.plate.radius_m + 0.03
        lo, hi = np.minimum(lo, [-r, -r, -0.02]), np.maximum(hi, [r, r, 0.05])
        scene = mpm.Scene(lower=lo, upper=hi + [0, 0, 0.02], dx=state.dx_m)
        scene.add_plate(state.plate)
        if state.items:
            state.add_to(scene)
        return scene
    if isinstance(state, SceneState):
        x = np.asarray(state.positions_m, dtype=float)
        c = np.asarray(state.plate_center_m, dtype=float)
        r = (state.plate.radius_m if state.plate else 0.0) + 0.03
        lo = np.minimum(x.min(axis=0) if len(x) else c, c - [r, r, 0.02]) - 0.02
        hi = np.maximum(x.max(axis=0) if len(x) else c, c + [r, r, 0.05]) + 0.02
        dx = min(max(1e-3, float(np.cbrt(state.particle_volume_m3)) * 2), float(np.min(hi - lo)) / 12)
        # the scene keeps a few wall cells free at each side: particles must lie inside them
        wall = (mpm.engine.WALL_CELLS + 1) * dx
        scene = mpm.Scene(lower=lo - wall, upper=hi + wall, dx=dx)
        if state.plate is not None:
            scene.add_plate(state.plate, center=tuple(c))
        if len(x):
            # the renderer reads positions and colours only; the material is a placeholder
            scene.add_particles(mpm.materials.Elastic(E=1e4, nu=0.3, density=1000.0), x, state.particle_volume_m3, state.colors)
        return scene
    return state  # an mpm.Scene (built or not)


def sim2real(scene_state, camera, radius_m: float | None = None, generator=None, labels: tuple[str, ...] = ()) -> Observation:
    """Render a simulated plate as an Observation.

    Args:
        scene_state: an ``mpm.Scene`` (after or without running), a :class:`SceneState`, or the
            :class:`perception.real2sim.SceneContent` of Real2Sim.
        camera: an ``mpm.Camera`` in the scene frame (see :func:`sim2real_camera`).
        radius_m: particle splat radius, m; None -> mpm.render's default (0.75 x particle spacing).
        generator: optional depth-conditioned image model (``ControlNetRenderer``) applied to the
            render; None keeps the pure texture transfer.
        labels: food classes in view, for the generator's prompt.
    Returns:
        Observation: rgb (H, W, 3) uint8, depth (H, W) float32 m (0 where nothing is hit), K of
        the camera, camera_pose = T_plate_camera (the scene's plate frame; the scene frame if
        it has no plate), particle_spacing_m = the particles' mean spacing.
    """
    return sim2real_indexed(scene_state, camera, radius_m, generator, labels)[0]


def sim2real_indexed(scene_state, camera, radius_m: float | None = None, generator=None,
                     labels: tuple[str, ...] = ()) -> tuple[Observation, np.ndarray]:
    """:func:`sim2real`, plus the (H, W) int64 index of the particle each pixel shows (-1 where
    the plate or nothing is seen), in the order of the scene's particles. A generator repaints
    colours only, so the index holds for its image too."""
    from mpm.render import particle_spacing, render_indexed
    from skills.geometry import matrix_from_quat

    scene = _as_scene(scene_state)
    rgb, depth, index = render_indexed(scene, camera, radius_m=radius_m)
    spacing = particle_spacing(scene)
    if generator is not None:
        rgb = generator(rgb, depth, labels)
    K = np.array([[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat(np.asarray(camera.quat, dtype=float))
    origin = np.asarray(scene.plate.center_m, dtype=float) if getattr(scene, "plate", None) is not None else np.zeros(3)
    T[:3, 3] = np.asarray(camera.position_m, dtype=float) - origin
    return Observation(rgb, depth, K, T, spacing), index


#: Side of the painted patch that rendered prototypes are drawn from, px; the features are read
#: on its central PROTOTYPE_PATCH_PX square, away from the slab's edges.
RENDER_PATCH_PX = 160
PROTOTYPE_PATCH_PX = 96


@lru_cache(maxsize=16)
def rendered_prototypes(pixel_m: float, spacing_m: float):
    """Food colour/texture prototypes as Sim2Real draws them from particles ``spacing_m`` apart.

    A rendered outcome holds no texture finer than its splats: the oatmeal of a fast-quality
    render (particles ~5 mm apart) keeps about half the texture of the camera's oatmeal, and the
    segmenter took it for a fragment of its neighbour. These prototypes go the way the outcome
    went: each food's texture is painted at ``pixel_m`` with the camera's noise (what Real2Sim
    sees), a flat slab under it is sampled into particles at ``spacing_m``, each carrying the
    colour of the pixel below it (Real2Sim), and the slab is rendered straight down at the same
    pixel size (Sim2Real).

    Args:
        pixel_m: metres per pixel at the food (as for ``foodclass.palette_prototypes``).
        spacing_m: particle spacing of the render, m.
    Returns:
        foodclass.Prototypes over skills.FOOD_CLASSES.
    """
    import mpm
    from skills import FOOD_CLASSES

    from .foodclass import Prototypes, features, painted_patch
    from .mesh import heightfield_mesh, sample_particles
    from .observation import look_at_pose

    pix, sp = float(pixel_m), float(spacing_m)
    n = RENDER_PATCH_PX
    half = n * pix / 2
    z_cam = 0.43  # any height: fx is chosen so that a pixel covers ``pix`` at the slab's top
    T = look_at_pose((0.0, 0.0, z_cam), (0.0, 0.0, 0.0))
    cam = mpm.Camera(n, n, z_cam / pix, z_cam / pix, (n - 1) / 2, (n - 1) / 2, (0.0, 0.0, z_cam),
                     _camera_quat(T[:3, :3]))
    thick = 0.008
    slab = heightfield_mesh(np.full((n, n), thick, np.float32), np.ones((n, n), bool), (-half, -half), pix)
    rng = np.random.default_rng(12345)
    pos = sample_particles(slab, sp, rng)
    pos[:, 2] -= thick  # the slab's top at z = 0
    ij = np.clip(((pos[:, :2] + half) / pix).astype(int), 0, n - 1)
    a = (n - PROTOTYPE_PATCH_PX) // 2
    inner = np.zeros((n, n), bool)
    inner[a:a + PROTOTYPE_PATCH_PX, a:a + PROTOTYPE_PATCH_PX] = True
    means = []
    for food in FOOD_CLASSES:
        t = painted_patch(food, n, rng, pix)
        img = sim2real(SceneState(pos, t[ij[:, 1], ij[:, 0]], sp**3), cam)
        means.append(features(img.rgb, inner & img.valid))
    return Prototypes(FOOD_CLASSES, np.array(means))
