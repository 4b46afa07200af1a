"""Food presets: the paper's ten foods, provenance, particle budgets; every preset runs."""
from __future__ import annotations

import numpy as np
import pytest

import mpm
from mpm import foods
from mpm.errors import UnknownFoodError
from skills import FOOD_CLASSES


def test_every_paper_food_has_a_preset_with_a_source():
    assert set(foods.names()) == set(FOOD_CLASSES)
    for name in FOOD_CLASSES:
        f = foods.get(name)
        assert f.name == name and len(f.source) > 40 and f.particles_per_cell >= 1
        assert all(0 <= c <= 1 for c in f.color)
        assert sum(c.fraction for c in f.components) == pytest.approx(1.0)
    assert isinstance(foods.get("mashed_potato").material, mpm.materials.HerschelBulkley)
    assert isinstance(foods.get("rice").material, mpm.materials.DruckerPrager)
    assert isinstance(foods.get("jello").material, mpm.materials.Elastic)
    mac = foods.get("mac_and_cheese")
    assert {type(c.material) for c in mac.components} == {mpm.materials.VonMises, mpm.materials.HerschelBulkley}


def test_unknown_food_lists_the_known_ones():
    with pytest.raises(UnknownFoodError, match="food 'pizza' has no preset; known: jello, tofu"):
        foods.get("pizza")


def test_particle_budget_scales_every_density_by_one_factor():
    f = [foods.get("rice"), foods.get("banana")]
    vols = [2e-5, 1e-5]
    dx = 0.004
    keep = foods.fit_budget(f, vols, dx, 10**7)
    assert keep == (f[0].particles_per_cell, f[1].particles_per_cell)
    want = sum(p.particles_per_cell * v / dx**3 for p, v in zip(f, vols, strict=True))
    cut = foods.fit_budget(f, vols, dx, int(want / 2))
    assert cut == pytest.approx((f[0].particles_per_cell / 2, f[1].particles_per_cell / 2), rel=1e-3)
    assert foods.fit_budget(f, vols, dx, 1) == (1.0, 1.0)


def test_a_plate_of_all_ten_foods_runs_without_diverging():
    s = mpm.Scene(lower=(-0.09, -0.05, -0.025), upper=(0.11, 0.05, 0.045), dx=0.004)
    bodies = []
    for k, name in enumerate(FOOD_CLASSES):
        x0 = -0.065 + (k % 5) * 0.032
        y0 = -0.02 if k < 5 else 0.002
        bodies.append(s.add_food(foods.get(name), (x0, y0, 0.0005), (x0 + 0.018, y0 + 0.018, 0.0155), particles_per_cell=4))
    s.add_ground(0.0, friction=0.5)
    s.run(0.01)  # the stiffest food (banana) sets dt ~ 6e-5 s: ~170 substeps
    for b in bodies:
        p = s.positions(b)
        assert np.all(np.isfinite(p)) and p[:, 2].min() > -0.003
    mac = bodies[FOOD_CLASSES.index("mac_and_cheese")]
    cols = s.colors(mac)
    assert len(np.unique(cols, axis=0)) == 2  # pasta and sauce particles
