"""A stroke into a compliant plate, played on the simulation's rigid one.

FLAIR cuts by pressing the fork into its silicone plate (up to 9 mm): the plate gives, and the
blade's whole lower edge reaches the bottom of the food even though the tines slope (at the cut's
pitch of 0.4 pi the edge rises 18 deg from the tip). The MPM plate is rigid to the food, so a
plan pressed only as deep as the robot's would leave the section under the raised part of the
edge uncut. The fork, though, may pass through the MPM plate (the plate constrains the food's
grid nodes after the fork does), so in simulation a pressing phase carries on down until the
whole lower edge of the blade is at the plate surface: that is what the compliant plate does to
the food.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from skills import SkillPlan
from skills.geometry import matrix_from_quat

from .geometry import ForkShape

#: How far above the plate surface the highest point of the blade's lower edge may stay, m.
EDGE_ABOVE_PLATE_M = 0.0005


def lower_edge_height(shape: ForkShape, tip_pos_m: np.ndarray, tip_quat: np.ndarray) -> float:
    """Height above the plate surface of the highest point of the blade sheet's lower edge, m,
    for a tip pose in the plate frame (position (3,) m, quaternion (4,) w x y z).

    The edge is the lowest point of the sheet's cross-section at each place along the tines;
    the sheet's outline is straight between its stations, so the stations bound it."""
    lo, hi = shape.blade_bounds()
    R = matrix_from_quat(np.asarray(tip_quat, dtype=float))
    heights = []
    for z, x_lo, x_hi in shape.blade_stations():
        corners = np.array([[x, y, z] for x in (x_lo, x_hi) for y in (lo[1], hi[1])])
        heights.append(float(np.min((corners @ R.T)[:, 2] + tip_pos_m[2])))
    return max(heights)


def press_to_plate(plan: SkillPlan, shape: ForkShape, edge_above_m: float = EDGE_ABOVE_PLATE_M) -> SkillPlan:
    """The plan as the simulation plays it: each stroke down with ``plate_press_m`` set goes on down,
    linearly over the phase, until at its end the blade's whole lower edge is within
    ``edge_above_m`` of the plate surface; later phases start from there (shifted down by the
    same amount, so the fork does not jump). Plans with no pressing phase come back unchanged."""
    if all(p.plate_press_m is None for p in plan.phases):
        return plan
    phases = []
    down = 0.0  # how much lower than planned the fork is at the start of the phase, m
    for p in plan.phases:
        offset = np.full(p.n, down)
        # Only a stroke down goes deeper; a phase that starts pressed and rises (a flick)
        # keeps the depth it inherits.
        if p.plate_press_m is not None and p.tip_pos_m[-1, 2] < p.tip_pos_m[0, 2]:
            extra = max(0.0, lower_edge_height(shape, p.tip_pos_m[-1] - [0.0, 0.0, down], p.tip_quat[-1]) - edge_above_m)
            span = float(p.t_s[-1] - p.t_s[0])
            ramp = (p.t_s - p.t_s[0]) / span if span > 0 else np.ones(p.n)
            offset = down + extra * ramp
            down += extra
        pos = np.array(p.tip_pos_m)
        pos[:, 2] -= offset
        phases.append(dataclasses.replace(p, tip_pos_m=pos))
    return dataclasses.replace(plan, phases=tuple(phases))


def swept_fraction(plan: SkillPlan, points_m: np.ndarray, shape: ForkShape | None = None, phase: str = "cut",
                   tolerance_m: float = 0.001, samples: int = 200) -> float:
    """Fraction of ``points_m`` (K, 3), plate frame, m, that the blade sheet passes through
    during the named phase (each point within the sheet, grown by ``tolerance_m``, at some
    instant). Pure geometry (no simulation): how much of a cut's section a stroke sweeps."""
    shape = shape or ForkShape()
    lo, hi = shape.blade_bounds()
    ph = next((p for p in plan.phases if p.name == phase), None)
    if ph is None:
        raise ValueError(f"plan {plan.skill!r} has no phase {phase!r}; phases: {', '.join(p.name for p in plan.phases)}")
    pts = np.asarray(points_m, dtype=float)
    swept = np.zeros(len(pts), bool)
    for t in np.linspace(ph.t_s[0], ph.t_s[-1], samples):
        s = plan.sample(float(t))
        local = (pts - s.tip_pos_m) @ matrix_from_quat(s.tip_quat)
        swept |= ((local[:, 1] >= lo[1] - tolerance_m) & (local[:, 1] <= hi[1] + tolerance_m)
                  & shape.over_blade(local, tolerance_m))
    return float(swept.mean())
