"""Food presets: the paper's ten soft-diet foods as constitutive models with SI parameters.

The numbers and their sources live in ``foods.toml`` next to this module. A preset has one or
more components (mac and cheese is pasta in a sauce), a particle density (the paper's adaptive
particle sampling) and a display colour.
"""
from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

from . import materials as M
from .errors import MaterialError, UnknownFoodError

_MODELS = {
    "Elastic": (M.Elastic, ("E", "nu", "density")),
    "VonMises": (M.VonMises, ("E", "nu", "yield_stress", "density")),
    "Snow": (M.Snow, ("E", "nu", "density", "critical_compression", "critical_stretch", "hardening")),
    "DruckerPrager": (M.DruckerPrager, ("E", "nu", "friction_angle_deg", "density", "cohesion")),
    "HerschelBulkley": (
        M.HerschelBulkley,
        ("density", "bulk_modulus", "yield_stress", "consistency", "flow_index", "shear_modulus"),
    ),
}


@dataclass(frozen=True)
class FoodComponent:
    """One material of a food, its volume fraction and colour (RGB in [0, 1])."""

    material: M.Material
    fraction: float
    color: tuple[float, float, float]


@dataclass(frozen=True)
class FoodPreset:
    """A food: components, particles per grid cell, colour and provenance.

    Attributes:
        name: one of skills.FOOD_CLASSES.
        components: the materials; fractions sum to 1.
        particles_per_cell: sampling density (particles per dx^3).
        color: display RGB in [0, 1] (the volume-weighted mean of the components).
        source: where the numbers come from.
    """

    name: str
    components: tuple[FoodComponent, ...]
    particles_per_cell: float
    color: tuple[float, float, float]
    source: str

    @property
    def material(self) -> M.Material:
        """The dominant component's material."""
        return max(self.components, key=lambda c: c.fraction).material


def _material(food: str, d: Mapping, where: str) -> M.Material:
    model = d.get("model")
    if model not in _MODELS:
        raise MaterialError(f"foods.toml [{where}] model = {model!r}; allowed: {', '.join(_MODELS)}")
    cls, keys = _MODELS[model]
    kwargs = {k: d[k] for k in keys if k in d}
    return cls(name=food, **kwargs)


def _preset(name: str, d: Mapping) -> FoodPreset:
    if "components" in d:
        comps = tuple(
            FoodComponent(_material(f"{name}.{i}", c, f"{name}.components[{i}]"), float(c["fraction"]), tuple(c["color"]))
            for i, c in enumerate(d["components"])
        )
    else:
        comps = (FoodComponent(_material(name, d, name), 1.0, tuple(d["color"])),)
    total = sum(c.fraction for c in comps)
    if not math.isclose(total, 1.0, rel_tol=1e-6):
        raise MaterialError(f"foods.toml [{name}] component fractions sum to {total}, not 1")
    color = tuple(sum(c.fraction * c.color[i] for c in comps) for i in range(3))
    return FoodPreset(name, comps, float(d["particles_per_cell"]), color, str(d["source"]))  # type: ignore[arg-type]


@lru_cache(maxsize=1)
def presets() -> dict[str, FoodPreset]:
    """Every preset of foods.toml, by name."""
    text = resources.files(__package__).joinpath("foods.toml").read_text()
    data = tomllib.loads(text)
    return {name: _preset(name, d) for name, d in data.items()}


def names() -> tuple[str, ...]:
    """Names of the presets (the paper's ten foods)."""
    return tuple(presets())


def get(name: str) -> FoodPreset:
    """The preset of a food class, e.g. ``get("mashed_potato")``.

    Raises:
        UnknownFoodError: the name is not one of the presets (the message lists them).
    """
    p = presets()
    if name not in p:
        raise UnknownFoodError(f"food {name!r} has no preset; known: {', '.join(p)}")
    return p[name]


def fit_budget(
    foods: Sequence[FoodPreset], volumes_m3: Sequence[float], dx_m: float, max_particles: int
) -> tuple[float, ...]:
    """Adaptive particle sampling: per-food particles per cell that fit a particle budget.

    Each food keeps its preset density unless the plate would exceed ``max_particles``; then
    every density is scaled by the same factor (never below 1 particle per cell, below which
    MPM loses material coherence).

    Args:
        foods: the items' presets.  volumes_m3: their volumes, m^3.  dx_m: grid spacing, m.
        max_particles: budget for all items together.
    Returns:
        particles_per_cell for each item.
    """
    cell = dx_m**3
    want = sum(f.particles_per_cell * v / cell for f, v in zip(foods, volumes_m3, strict=True))
    scale = min(1.0, max_particles / want) if want > 0 else 1.0
    return tuple(max(1.0, f.particles_per_cell * scale) for f in foods)


