"""Dry granular matter (Drucker-Prager) against the experiments of granular flow.

Both checks are 2-D experiments, run in plane strain (``Scene(plane_strain=True)``, a slab one
cell thick) at dx 2.5 mm, the resolution the issue's target names:

- the collapse of a rectangular column on a rough floor, whose run-out Lube, Huppert, Sparks
  and Freundt (2005, Phys. Rev. E 72, 041301) measured as dL / L0 = 1.2 a for a < 1.8 and
  1.9 a^(2/3) above (a = H0 / L0), for grains with friction angles of ~30 deg;
- the angle at which a heap steeper than the friction angle stops after slumping.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import mpm
from mpm.materials import Cone, DruckerPrager

DX = 0.0025
X_END = 0.036  # m: where the push of the rim check ends, 9 mm short of the rim's inner face
RUN = 0.3  # s: both flows stop within ~0.25 s (checked at 0.5 s: no further change)


def _lube(a: float) -> float:
    return 1.2 * a if a < 1.8 else 1.9 * a ** (2.0 / 3.0)


def _slab_scene(length: float, height: float) -> tuple[mpm.Scene, float, float]:
    """A plane-strain scene: the material starts at (x0, z0), 4 cells inside the walls."""
    x0 = z0 = 4 * DX
    s = mpm.Scene(lower=(0, 0, 0), upper=(x0 + length + 5 * DX, 9 * DX, z0 + height + 5 * DX), dx=DX,
                  plane_strain=True, expected_speed_m_s=math.sqrt(2 * 9.81 * height))
    return s, x0, z0


def _column_run_out(a: float, L0: float, material: DruckerPrager) -> float:
    """dL / L0 of a column L0 wide and a L0 high against the x wall, on a floor of mu 0.6."""
    H0 = a * L0
    s, x0, z0 = _slab_scene(L0 * (1 + 2.5 * _lube(a)), H0)
    b = s.add_box(material, (x0, 4 * DX, z0), (x0 + L0, 5 * DX, z0 + H0))
    s.add_ground(z0, friction=0.6)
    front0 = np.percentile(s.positions(b)[:, 0], 99.5)
    s.run(RUN)
    return float((np.percentile(s.positions(b)[:, 0], 99.5) - front0) / L0)


def _heap_angle(phi: float, theta0: float, base: float = 0.05) -> float:
    """Flank angle (deg) where a right-angled half heap of slope theta0 stops on a rough floor.

    The flank is the least-squares line through the deposit's surface (highest particle per
    cell-wide column) between 20 % and 80 % of its final height."""
    H = base * math.tan(math.radians(theta0))
    s, x0, z0 = _slab_scene(3.5 * base, H)
    x, vol = s.sample_box((x0, 4 * DX, z0), (x0 + base, 5 * DX, z0 + H), 8)
    x = x[x[:, 2] - z0 <= (base - (x[:, 0] - x0)) * math.tan(math.radians(theta0))]
    b = s.add_particles(DruckerPrager(E=2e5, nu=0.3, friction_angle_deg=phi, density=1500), x, vol)
    s.add_ground(z0, friction=20.0)  # sticky: the heap cannot slide on its base
    s.run(RUN)
    p = s.positions(b)
    col = np.floor(np.maximum(p[:, 0] - x0, 0.0) / DX).astype(int)
    xs = np.unique(col)
    top = np.array([p[col == c, 2].max() - z0 for c in xs])
    xc = (xs + 0.5) * DX
    h = top.max()
    flank = (top > 0.2 * h) & (top < 0.8 * h) & (xc > xc[np.argmax(top)])
    slope = -np.polyfit(xc[flank], top[flank], 1)[0]
    return math.degrees(math.atan(slope))


@pytest.mark.parametrize("a, L0", [(0.5, 0.04), (4.0, 0.015)])
def test_column_collapse_runs_out_as_far_as_lubes_grains(a, L0):
    """Below (a = 0.5) and above (a = 4) the scaling's transition, within +-35 % of Lube's
    experiment with phi = 30 deg. The engine gives 0.45 and 4.50 (Lube 0.60 and 4.79); the
    cone through Mohr-Coulomb's compression corners gave 0.32 and 2.76."""
    sand = DruckerPrager(E=2e5, nu=0.3, friction_angle_deg=30.0, density=1500)
    run_out = _column_run_out(a, L0, sand)
    assert run_out == pytest.approx(_lube(a), rel=0.35)


def test_compression_cone_is_too_strong_for_the_column():
    """The check can fail: the outer cone (phi = 30 deg acting as 44 deg in plane strain)
    stops the low column at about half of Lube's run-out."""
    sand = DruckerPrager(E=2e5, nu=0.3, friction_angle_deg=30.0, density=1500, cone=Cone.COMPRESSION)
    assert _column_run_out(0.5, 0.04, sand) < 0.65 * _lube(0.5)


def test_a_slumped_heap_stops_at_or_below_its_friction_angle_and_follows_it():
    """A cohesionless heap 10 deg steeper than phi slumps and stops no steeper than phi and
    within 10 deg below it (a slumping heap overshoots: the engine stops at 19.9 deg for
    phi 20 and 32.1 deg for phi 40); the two differ by most of the 20 deg between them."""
    angles = {phi: _heap_angle(phi, phi + 10.0) for phi in (20.0, 40.0)}
    for phi, angle in angles.items():
        assert phi - 10.0 < angle < phi + 1.0, angles
    assert angles[40.0] - angles[20.0] > 8.0, angles


def _push_rice_toward_the_rim(rim_height_m: float) -> float:
    """Share of a rice mound (the preset, 24 x 24 x 18 mm) that ends past the rim's inner face
    (on the rim or beyond it) after a fork pushes it along +x to X_END (a push that does not
    stop on force)."""
    import skills
    from skills.geometry import tine_frame

    q = tine_frame((0, 0, -1), (0, 1, 0))  # tines down, face normal +x: a pusher
    plate = skills.Plate(radius_m=0.045, rim_height_m=rim_height_m)
    z = 0.003

    def phase(name, t, pos, contact=False):
        n = len(t)
        return skills.Phase(name, np.asarray(t, float), np.asarray(pos, float), np.tile(q, (n, 1)), np.zeros(n),
                            np.zeros(n), 40.0, None, contact)

    plan = skills.SkillPlan("push_pos_x", (
        phase("approach", [0.0, 0.05], [[-0.005, 0, 0.03], [-0.005, 0, z]]),
        phase("push", [0.06, 0.66], [[-0.005, 0, z], [X_END, 0, z]], contact=True),
        phase("retreat", [0.7, 0.8], [[X_END, 0, z], [X_END, 0, 0.05]]),
    ), plate=plate)
    s = mpm.Scene(lower=(-0.03, -0.04, -0.03), upper=(0.09, 0.04, 0.06), dx=0.004)
    rice = s.add_food(mpm.foods.get("rice"), (0.0, -0.012, 0.0005), (0.024, 0.012, 0.0185))
    s.add_plate(plate, friction=0.5)
    s.add_fork(plan, friction=0.3)
    s.run(1.0)
    x = s.positions(rice)
    return float((np.hypot(x[:, 0], x[:, 1]) > plate.radius_m).mean())


@pytest.mark.slow
def test_a_pushed_rice_mound_stays_behind_a_high_rim_and_spills_over_a_low_one():
    """The paper's second failure (its Fig. 5c): granular food pushed against the wall of the
    plate spills over it. An 18 mm mound pushed toward a 20 mm rim heaps against it and stays
    inside (a percent or two of the grains end within the wall's 4 mm grid cell); toward a 4 mm
    rim some of it goes onto the rim and over: 6 % with the robot's fork, whose row narrows to
    12 mm at the tips that push (15 % with the earlier 19 mm wide boxes)."""
    kept = _push_rice_toward_the_rim(0.02)
    spilled = _push_rice_toward_the_rim(0.004)
    assert kept < 0.03, kept
    assert spilled > max(0.05, 2 * kept), (spilled, kept)
