"""mpm: MLS-MPM food physics in Taichi (SI units, z up).

    import mpm
    scene = mpm.Scene(lower=(-0.05, -0.05, -0.01), upper=(0.05, 0.05, 0.06), dx=0.004)
    body = scene.add_box(mpm.materials.Elastic(E=5e3, nu=0.3, density=1050), lower, upper)
    scene.add_ground(z=0.0, friction=0.5)
    scene.run(0.2)
    scene.positions(body)

Nothing here initialises Taichi: the first scene that is built does (see :mod:`mpm.runtime`).
"""
from . import foods, geometry, materials, plate_press, runtime
from .errors import (
    ArchError,
    MaterialError,
    MPMError,
    SceneError,
    SimulationDiverged,
    UnknownFoodError,
)
from .geometry import Box, ForkShape, PlateShape
from .render import Camera
from .scene import Body, Scene
from .sensor import PhaseEvent, Wrench

__all__ = [
    "foods",
    "geometry",
    "materials",
    "plate_press",
    "runtime",
    "ArchError",
    "Body",
    "Box",
    "Camera",
    "ForkShape",
    "MaterialError",
    "MPMError",
    "PhaseEvent",
    "PlateShape",
    "Scene",
    "SceneError",
    "SimulationDiverged",
    "UnknownFoodError",
    "Wrench",
    "foods",
    "materials",
]
