"""What Real2Sim hands on: reconstructed items with their particles, on a plate.

Its own module so that Sim2Real (which renders a SceneContent) and Real2Sim (which builds one)
both import it without importing each other.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from skills import FoodItem, Plate

from .footprint import PlateGrid


@dataclass(frozen=True)
class QualityFlags:
    """How much of an item was observed.

    Attributes:
        pixels: mask pixels.
        depth_holes: mask pixels without depth, filled from their nearest valid neighbour.
        filled_cells: footprint cells no pixel landed in (closed gaps), of ``cells``.
        cells: footprint cells.
        touches_border: the mask reaches the image border (the item may be cut off).
        single_pixel: the mask is one pixel (extent and volume are one pixel's footprint).
        plate_found: False when no plate plane was found and z = 0 of the plate frame was used.
    """

    pixels: int
    depth_holes: int
    filled_cells: int
    cells: int
    touches_border: bool
    single_pixel: bool
    plate_found: bool = True

    @property
    def hole_fraction(self) -> float:
        return self.depth_holes / self.pixels if self.pixels else 0.0


@dataclass(frozen=True, eq=False)
class ItemContent:
    """One reconstructed item.

    Attributes:
        item: the skills.FoodItem (plate frame).
        preset: mpm.foods preset name (the food class).
        positions_m: (N, 3) particle positions, plate frame, m.
        colors: (N, 3) particle RGB in [0, 1] from the image.
        particle_volume_m3: rest volume of each particle (mesh volume / N), m^3.
        mesh: the watertight trimesh.Trimesh (plate frame), or None if meshing was skipped.
        footprint: (n, n) bool footprint on ``grid``; heights_m: (n, n) float32 heights, m.
        quality: :class:`QualityFlags`.
        confidence: the segmenter's confidence.
    """

    item: FoodItem
    preset: str
    positions_m: np.ndarray
    colors: np.ndarray
    particle_volume_m3: float
    mesh: object
    footprint: np.ndarray
    heights_m: np.ndarray
    quality: QualityFlags
    confidence: float = 1.0


@dataclass(frozen=True, eq=False)
class SceneContent:
    """What an mpm.Scene needs from Real2Sim: items with particles, on a plate.

    Attributes:
        items: reconstructed items, in instance order.
        plate: the plate (skills.Plate; the plate frame is the scene frame at ``add_to``'s center).
        grid: the plate-plane grid of the footprints.
        dx_m: the grid spacing the particle densities refer to, m.
    """

    items: tuple[ItemContent, ...]
    plate: Plate
    grid: PlateGrid
    dx_m: float

    @property
    def food_items(self) -> tuple[FoodItem, ...]:
        return tuple(c.item for c in self.items)

    @property
    def n_particles(self) -> int:
        return int(sum(len(c.positions_m) for c in self.items))

    def bounds(self, margin_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(lower (3,), upper (3,)) of all particles, plate frame, m, grown by margin_m."""
        if not self.items:
            r = self.plate.radius_m
            return np.array([-r, -r, 0.0]) - margin_m, np.array([r, r, 0.0]) + margin_m
        p = np.concatenate([c.positions_m for c in self.items])
        return p.min(axis=0) - margin_m, p.max(axis=0) + margin_m

    def add_to(self, scene, center_m=(0.0, 0.0, 0.0)) -> list:
        """Add every item's particles to an unbuilt ``mpm.Scene`` whose plate frame is at center_m.

        Each item goes in as its food preset (composites keep their component mix) and then
        takes its particles' image colours. Returns the mpm Body of each item.
        """
        import mpm

        bodies = []
        c = np.asarray(center_m, dtype=float)
        for it in self.items:
            preset = mpm.foods.get(it.preset)
            body = scene.add_food(preset, positions=it.positions_m + c, particle_volume_m3=it.particle_volume_m3)
            scene.set_colors(it.colors, body)
            bodies.append(body)
        return bodies
