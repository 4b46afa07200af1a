"""Bite-acquisition skills: skewer, scoop, twirl (FLAIR's parameterizations, reused by REPeat).

Numbers follow empriselab/FLAIR ``skill_library.py`` at commit 5004223 and
empriselab/feeding-deployment (``reference/flair_skills.md``) unless stated otherwise. Positions
are in the plate frame (z = 0 on the plate's top surface).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .base import Range, Skill, SkillKind, dir2, frame_down, half_extent_along, rim_distance, toward_robot, unit, xy3
from .build import Key, PhaseBuilder
from .food import FoodItem, Plate
from .geometry import TINE_RADIUS_M, TINE_ROW_HALF_SPAN_M
from .plan import SkillPlan

#: FLAIR's "dip" wrist preset: pitch 0.4 pi (used by the scooping pickup of skewer and twirl).
DIP_PITCH_RAD = 0.4 * math.pi
#: Tip height above the plate when the skill means "at plate height", m: the tines' radius plus
#: a little, so that kinematic validation does not count a grazing tine as a collision.
PLATE_CLEARANCE_M = 0.002
#: FLAIR's scooping pickup (``skill_library.scooping_pickup``): while the wrist pitches to its end,
#: the arm's tool frame moves d/8 along the tines (down) and 3d/4 back, d the distance from the
#: utensil's pitch axis to the tip (0.045083 + 0.095 m, FLAIR's xacro). The tip then rises ~8 cm
#: and comes ~3 cm forward, scooping under the food.
PITCH_AXIS_TO_TIP_M = 0.045083 + 0.095
PICKUP_DOWN_SHARE = 1.0 / 8.0
PICKUP_BACK_SHARE = 3.0 / 4.0
#: Samples of the pickup's path (the arm and the wrist move together along it).
PICKUP_SAMPLES = 24
#: Peak wrist rate of the pickup, rad/s: under FLAIR's 0.8 rad/s pitch cap (the default limit in
#: force), so that the arm's tracker, which holds the cap, does not fall behind the path.
PICKUP_PITCH_RATE_RAD_S = 0.7
#: Margin between the twirl's pickup arc (its tip) and the rim's inner face, m: the row of
#: tines' half span (the outer tines sweep beside the tip) plus 5 mm.
TWIRL_RIM_MARGIN_M = TINE_ROW_HALF_SPAN_M + TINE_RADIUS_M + 0.005
#: The twirl's roll ramps up to its rate and down from it over this long, s (the roll cruises in
#: between): 20 rad/s^2 of the utensil's limits reached 1 rad/s in 0.05 s; a gentler ramp keeps
#: the noodles' tug smooth.
TWIRL_RAMP_S = 0.5


def twirl_pickup_room(plate: Plate) -> float:
    """Room to the rim the twirl's pickup direction needs from the twirl point, m: how far the
    pickup carries the tip sideways before it has risen above the rim, plus
    :data:`TWIRL_RIM_MARGIN_M`."""
    rise = max(0.0, plate.rim_height_m - PLATE_CLEARANCE_M)
    ahead = 0.0
    for s in np.linspace(0.0, 1.0, 201):
        up, fwd = _pickup_offset(float(s), 0.0, DIP_PITCH_RAD)
        if up > rise:
            break
        ahead = max(ahead, fwd)
    return ahead + TWIRL_RIM_MARGIN_M


def _pickup_offset(s: float, p0: float, p1: float) -> tuple[float, float]:
    """(up, forward) of the tip from its start, m, at share ``s`` of FLAIR's scooping pickup
    from pitch ``p0`` to ``p1`` (forward: along the face normal the tines tilt toward)."""
    d = PITCH_AXIS_TO_TIP_M
    th = p0 + s * (p1 - p0)
    # the pitch axis, from the tip at the start: d up the tines (tilted by p0), then the arm's move
    ax_up = d * math.cos(p0) - s * PICKUP_DOWN_SHARE * d
    ax_fwd = -d * math.sin(p0) - s * PICKUP_BACK_SHARE * d
    return ax_up - d * math.cos(th), ax_fwd + d * math.sin(th)


#: Force limits (safety faults), N: ADA's acquisition thresholds (approach 15-20 N, extraction
#: 50 N; reference/safety.md) -- below FLAIR's 30 N that was never enforced.
APPROACH_LIMIT_N = 20.0
CONTACT_LIMIT_N = 25.0
EXTRACT_LIMIT_N = 50.0


def _away_from_robot(direction_xy: np.ndarray, plate: Plate) -> np.ndarray:
    """Of a direction and its opposite, the one pointing away from the robot base."""
    d = unit(np.asarray(direction_xy, dtype=float)[:2])
    return d if float(d @ toward_robot(plate)) <= 0 else -d


def _pickup(b: PhaseBuilder, face: np.ndarray, pitch_end: float) -> PhaseBuilder:
    """FLAIR's scooping pickup as a phase of ``b``: the wrist pitches from the current key's pitch
    to ``pitch_end`` while the arm moves the pitch axis d/8 down and 3d/4 back (see
    :data:`PICKUP_BACK_SHARE`), the wrist at :data:`PICKUP_PITCH_RATE_RAD_S` at its peak."""
    f = np.array([face[0], face[1], 0.0])
    start = b.key
    p0 = start.pitch

    def key_at(s: float) -> Key:
        up, fwd = _pickup_offset(s, p0, pitch_end)
        return start.moved(pos=start.pos + up * np.array([0.0, 0.0, 1.0]) + fwd * f, pitch=p0 + s * (pitch_end - p0))

    duration = 1.875 * abs(pitch_end - p0) / PICKUP_PITCH_RATE_RAD_S
    return b.path("pickup", key_at, duration, PICKUP_SAMPLES, CONTACT_LIMIT_N, contact=True)


@dataclass(frozen=True)
class Skewer(Skill):
    """Skewer: above the item, tines perpendicular to its major axis, down into it, FLAIR's
    scooping pickup (the wrist pitches to 0.4 pi while the arm moves the pitch axis d/8 down and
    3d/4 back: the tip rises ~8 cm and comes ~3 cm forward, under the food) and lift.

    Where this differs from FLAIR, and why: FLAIR goes down to ``max(top - 0.01, plate
    height)``, the tips at the plate where the food is thin; here the fork's lowest point stays
    ``PLATE_CLEARANCE_M`` (2 mm) above the plate, because the kinematic validation holds a tine
    on the (rigid) plate for a collision, and the depth into the food is feeding-deployment's.
    FLAIR's wrist pitches the pickup at up to ~1.35 rad/s; here at 0.7 rad/s, under the 0.8 rad/s
    cap FLAIR's own wrist controller sets.

    Parameters (FLAIR / feeding-deployment):
        point_xy: skewer point, m (default: the item's centroid, FLAIR's minAreaRect centre).
        major_axis_rad: item major axis (default: the item's).
        depth_m: how far below the item's top the tips go; feeding-deployment 0.015 m, range
            0.01-0.05 m. The tips never go below ``PLATE_CLEARANCE_M``.
        approach_height_m: hover height above the item's top (FLAIR: 5 cm).
        pickup_pitch_rad: utensil pitch at the end of the pickup (FLAIR: 0.4 pi).
        descend_speed_m_s, speed_m_s: contact and free-space tip speeds.
    """

    name: ClassVar[str] = "skewer"
    kind: ClassVar[SkillKind] = SkillKind.ACQUISITION
    RANGES: ClassVar[dict[str, Range]] = {
        "depth_m": Range(0.01, 0.05, "m"),
        "approach_height_m": Range(0.02, 0.15, "m"),
        "pickup_pitch_rad": Range(0.0, math.pi / 2, "rad"),
        "descend_speed_m_s": Range(0.005, 0.2, "m/s"),
        "speed_m_s": Range(0.01, 0.3, "m/s"),
    }
    point_xy: tuple[float, float] | None = None
    major_axis_rad: float | None = None
    depth_m: float = 0.015
    approach_height_m: float = 0.05
    pickup_pitch_rad: float = DIP_PITCH_RAD
    descend_speed_m_s: float = 0.03
    speed_m_s: float = 0.08

    @classmethod
    def for_food(cls, food: FoodItem, plate: Plate, *, neighbours: Sequence[FoodItem] = ()) -> Skewer:
        # Thin items: never ask for more depth than the item has above the clearance.
        depth = min(max(0.01, food.height_m - PLATE_CLEARANCE_M), 0.015 if food.height_m > 0.012 else 0.01)
        return cls(point_xy=tuple(food.xy), major_axis_rad=food.major_axis_rad, depth_m=max(0.01, depth))

    def plan(self, food: FoodItem, plate: Plate) -> SkillPlan:
        xy = np.asarray(self.point_xy if self.point_xy is not None else food.xy)
        axis = self.major_axis_rad if self.major_axis_rad is not None else food.major_axis_rad
        top = food.centroid_m[2] + food.height_m
        # FLAIR: yaw = -major_axis - 90 deg, i.e. the tine row perpendicular to the major axis,
        # so the face normal (pickup direction) runs along the major axis.
        face = _away_from_robot(dir2(axis)[:2], plate)
        F = frame_down(face)
        k0 = Key(xy3(xy, top + self.approach_height_m), F)
        z_in = max(top - self.depth_m, k0.over_plate(xy[0], xy[1], PLATE_CLEARANCE_M).pos[2])
        b = PhaseBuilder(k0)
        b.move("approach", [k0.moved(pos=xy3(xy, top + 0.01))], self.speed_m_s, APPROACH_LIMIT_N)
        b.move("contact", [k0.moved(pos=xy3(xy, z_in))], self.descend_speed_m_s, CONTACT_LIMIT_N, contact=True)
        # Scooping pickup: the tines tilt toward the face side so the food rests on them.
        _pickup(b, face, self.pickup_pitch_rad)
        b.move("extract", [b.key.moved(pos=b.key.pos + [0, 0, self.approach_height_m + 0.02])], self.speed_m_s,
               EXTRACT_LIMIT_N)
        return self._plan(b.phases, food, plate)


@dataclass(frozen=True)
class Scoop(Skill):
    """Scoop: tines tilted toward the plate (utensil pitch 1.0 rad), skim from the start point
    to the end point at plate height, pitch up to 0.4 pi to hold the food, lift.

    Parameters:
        start_xy, end_xy: skim start and end, m. REPeat scoops "from the sparsest region to the
            closest wall support"; default: from behind the item toward the nearest rim point.
        scoop_pitch_rad: utensil pitch while skimming (FLAIR scoop preset: 1.0 rad).
        lift_pitch_rad: utensil pitch after the skim (FLAIR: 0.4 pi).
        approach_height_m: hover height above the start (FLAIR: 7 cm).
        skim_speed_m_s, speed_m_s: contact and free-space tip speeds.
    """

    name: ClassVar[str] = "scoop"
    kind: ClassVar[SkillKind] = SkillKind.ACQUISITION
    RANGES: ClassVar[dict[str, Range]] = {
        "scoop_pitch_rad": Range(0.3, 1.4, "rad"),
        "lift_pitch_rad": Range(0.3, math.pi / 2, "rad"),
        "approach_height_m": Range(0.02, 0.15, "m"),
        "skim_speed_m_s": Range(0.005, 0.2, "m/s"),
        "speed_m_s": Range(0.01, 0.3, "m/s"),
    }
    start_xy: tuple[float, float] | None = None
    end_xy: tuple[float, float] | None = None
    scoop_pitch_rad: float = 1.0
    lift_pitch_rad: float = DIP_PITCH_RAD
    approach_height_m: float = 0.07
    skim_speed_m_s: float = 0.03
    speed_m_s: float = 0.08

    @classmethod
    def for_food(cls, food: FoodItem, plate: Plate, *, neighbours: Sequence[FoodItem] = ()) -> Scoop:
        c = food.xy
        r = float(np.linalg.norm(c))
        # The nearest wall support is the rim point on the ray from the centre through the item;
        # an item at the centre scoops away from the robot.
        u = c / r if r > 0.01 else -toward_robot(plate)
        h = half_extent_along(food, u)
        start = c - u * (h + 0.012)
        room = rim_distance(c, u, plate) - 0.018  # the tips stop short of the rim
        end = c + u * max(min(h + 0.01, room), 0.0)
        if np.linalg.norm(end - start) < 0.02:
            end = start + u * 0.02
        return cls(start_xy=tuple(start), end_xy=tuple(end))

    def plan(self, food: FoodItem, plate: Plate) -> SkillPlan:
        if self.start_xy is None or self.end_xy is None:
            derived = self.for_food(food, plate)
            return dataclasses.replace(self, start_xy=self.start_xy or derived.start_xy,
                                       end_xy=self.end_xy or derived.end_xy).plan(food, plate)
        a, e = np.asarray(self.start_xy), np.asarray(self.end_xy)
        u = unit(e - a)
        F = frame_down(u)
        k0 = Key(xy3(a, self.approach_height_m), F, pitch=self.scoop_pitch_rad)
        down = k0.over_plate(a[0], a[1], PLATE_CLEARANCE_M)
        b = PhaseBuilder(k0.moved(pos=down.pos + [0, 0, self.approach_height_m]))
        b.move("approach", [down], self.speed_m_s, APPROACH_LIMIT_N)
        b.move("skim", [down.over_plate(e[0], e[1], PLATE_CLEARANCE_M)], self.skim_speed_m_s, CONTACT_LIMIT_N,
               contact=True)
        lifted = b.key.moved(pitch=self.lift_pitch_rad).over_plate(e[0], e[1], PLATE_CLEARANCE_M + 0.008)
        b.move("lift_tilt", [lifted], self.skim_speed_m_s, CONTACT_LIMIT_N, contact=True, angular_speed_rad_s=0.8)
        b.move("extract", [b.key.moved(pos=b.key.pos + [0, 0, self.approach_height_m])], self.speed_m_s,
               EXTRACT_LIMIT_N)
        return self._plan(b.phases, food, plate)


@dataclass(frozen=True)
class Twirl(Skill):
    """Twirl (noodles): above the densest point, down to the plate, roll the utensil through
    ``turns`` full turns (REPeat: 2; FLAIR: roll -4 pi) at FLAIR's 1 rad/s, FLAIR's scooping
    pickup (see :class:`Skewer`), lift.

    Where this differs from FLAIR, and why: FLAIR twirls at the densest point of a noodle
    heatmap with a yaw of 90 deg plus an angle a small network estimates; a :class:`FoodItem`
    carries no density map, so the point is the item's centroid and the yaw, which the roll makes
    irrelevant to the twirl itself, is chosen for the pickup (away from the robot, aside near the
    rim). The lowest point stays 2 mm above the plate (see :class:`Skewer`).

    Parameters:
        point_xy: twirl point, m (default: the item's centroid as the densest-pile estimate).
        angle_rad: direction the tines tilt in the pickup, rad (FLAIR sets the yaw from the
            pile's angle; the twirl is yaw-free, so the default tilts away from the robot, or
            aside, up to 85 deg, where the rim is closer than :func:`twirl_pickup_room`).
        turns: full roll turns (> 0, at most 4; FLAIR's roll range is +-8 turns).
        approach_height_m: hover height (FLAIR: 5 cm).
        roll_speed_rad_s: roll rate during the twirl (FLAIR: at most 1 rad/s, its wrist cap). A
            robot's time parameterization slows a faster twirl to the wrist limit in force (the
            FLAIR caps by default; ``robots.load(name, utensil_speed="drive")`` for the drives').
    """

    name: ClassVar[str] = "twirl"
    kind: ClassVar[SkillKind] = SkillKind.ACQUISITION
    RANGES: ClassVar[dict[str, Range]] = {
        "turns": Range(0.0, 4.0, "turns", open_lo=True),
        "approach_height_m": Range(0.02, 0.15, "m"),
        "roll_speed_rad_s": Range(0.5, 8.0, "rad/s"),
        "pickup_pitch_rad": Range(0.0, math.pi / 2, "rad"),
        "speed_m_s": Range(0.01, 0.3, "m/s"),
    }
    point_xy: tuple[float, float] | None = None
    angle_rad: float | None = None
    turns: float = 2.0
    approach_height_m: float = 0.05
    roll_speed_rad_s: float = 1.0
    pickup_pitch_rad: float = DIP_PITCH_RAD
    speed_m_s: float = 0.08

    @classmethod
    def for_food(cls, food: FoodItem, plate: Plate, *, neighbours: Sequence[FoodItem] = ()) -> Twirl:
        # The twirl itself does not care about yaw; the pickup does: tilt away from the robot
        # (the arm then pulls the flange back toward itself, the easy direction). The pickup's
        # arc carries the tip ~5 cm along that direction close to the plate: a pile by the rim
        # tilts, still away from the robot, as little aside as gives it that room.
        away = -toward_robot(plate)
        base = math.atan2(away[1], away[0])
        need = twirl_pickup_room(plate)
        best = (-1.0, base)
        for k in range(0, 18):
            for sign in ((1.0,) if k == 0 else (1.0, -1.0)):
                a = base + sign * math.radians(5.0 * k)  # up to 85 deg aside: never toward the robot
                room = rim_distance(food.xy, dir2(a)[:2], plate)
                if room >= need:
                    return cls(point_xy=tuple(food.xy), angle_rad=a)
                best = max(best, (room, a))
        return cls(point_xy=tuple(food.xy), angle_rad=best[1])

    def plan(self, food: FoodItem, plate: Plate) -> SkillPlan:
        xy = np.asarray(self.point_xy if self.point_xy is not None else food.xy)
        ang = self.angle_rad if self.angle_rad is not None else math.atan2(-toward_robot(plate)[1], -toward_robot(plate)[0])
        F = frame_down(_away_from_robot(dir2(ang)[:2], plate))
        top = food.centroid_m[2] + food.height_m
        k0 = Key(xy3(xy, top + self.approach_height_m), F)
        b = PhaseBuilder(k0)
        b.move("approach", [k0.moved(pos=xy3(xy, top + 0.005))], self.speed_m_s, APPROACH_LIMIT_N)
        b.move("descend", [k0.over_plate(xy[0], xy[1], PLATE_CLEARANCE_M)], 0.03, CONTACT_LIMIT_N, contact=True)
        # FLAIR's wrist controller saturates: the roll turns at its cap, not a smootherstep's mean
        b.move("twirl", [b.key.moved(roll=-2 * math.pi * self.turns)], 0.03, CONTACT_LIMIT_N, contact=True,
               angular_speed_rad_s=self.roll_speed_rad_s, cruise_ramp_s=TWIRL_RAMP_S)
        face = _away_from_robot(dir2(ang)[:2], plate)
        _pickup(b, face, self.pickup_pitch_rad)
        b.move("extract", [b.key.moved(pos=b.key.pos + [0, 0, self.approach_height_m + 0.02])], self.speed_m_s,
               EXTRACT_LIMIT_N)
        return self._plan(b.phases, food, plate)
