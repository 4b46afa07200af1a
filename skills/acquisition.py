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
#: The scooping pickup turns the tines about a point this far behind the tip (inside the food):
#: the tip rises and advances on an arc. Turning about the tip itself would swing the flange
#: through ~17 cm (the pitch-axis-to-tip lever is 0.14 m); this pivot halves that.
PICKUP_PIVOT_M = 0.05
#: Margin between the twirl's pickup arc (its tip) and the rim's inner face, m: the row of
#: tines' half span (the outer tines sweep beside the tip) plus 5 mm.
TWIRL_RIM_MARGIN_M = TINE_ROW_HALF_SPAN_M + TINE_RADIUS_M + 0.005
#: The twirl's roll ramps up to its rate and down from it over this long, s (the roll cruises in
#: between): 20 rad/s^2 of the utensil's limits reached 1 rad/s in 0.05 s; a gentler ramp keeps
#: the noodles' tug smooth.
TWIRL_RAMP_S = 0.5


def twirl_pickup_room(plate: Plate) -> float:
    """Room to the rim the twirl's pickup direction needs from the twirl point, m: how far the
    pickup arc carries the tip sideways before it has risen above the rim, plus
    :data:`TWIRL_RIM_MARGIN_M` (52 mm for a 2 cm rim)."""
    rise = max(0.0, plate.rim_height_m - PLATE_CLEARANCE_M)
    th = math.acos(max(-1.0, 1.0 - rise / PICKUP_PIVOT_M)) if rise < 2 * PICKUP_PIVOT_M else math.pi
    return PICKUP_PIVOT_M * math.sin(min(th, DIP_PITCH_RAD)) + TWIRL_RIM_MARGIN_M


#: Force limits (safety faults), N: ADA's acquisition thresholds (approach 15-20 N, extraction
#: 50 N; reference/safety.md) -- below FLAIR's 30 N that was never enforced.
APPROACH_LIMIT_N = 20.0
CONTACT_LIMIT_N = 25.0
EXTRACT_LIMIT_N = 50.0


def _away_from_robot(direction_xy: np.ndarray, plate: Plate) -> np.ndarray:
    """Of a direction and its opposite, the one pointing away from the robot base."""
    d = unit(np.asarray(direction_xy, dtype=float)[:2])
    return d if float(d @ toward_robot(plate)) <= 0 else -d


def _pickup_arc(key: Key, face: np.ndarray, pitch_end: float, steps: int = 6) -> list[Key]:
    """Keys of the scooping pickup: pitch from the key's to ``pitch_end`` while the tip turns on
    a circle of radius PICKUP_PIVOT_M about a pivot behind it on the tine axis."""
    f = np.array([face[0], face[1], 0.0])
    p0 = key.pitch
    pivot = key.pos + PICKUP_PIVOT_M * np.array([0.0, 0.0, 1.0])  # the tines start pointing down
    keys = []
    for k in range(1, steps + 1):
        th = p0 + (pitch_end - p0) * k / steps
        tip = pivot + PICKUP_PIVOT_M * (math.cos(th) * np.array([0.0, 0.0, -1.0]) + math.sin(th) * f)
        keys.append(key.moved(pos=tip, pitch=th))
    return keys


@dataclass(frozen=True)
class Skewer(Skill):
    """Skewer: above the item, tines perpendicular to its major axis, down into it, a scoop-like
    pickup (the utensil pitches to 0.4 pi while the tip moves forward and up) and lift.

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
        b.move("pickup", _pickup_arc(b.key, face, self.pickup_pitch_rad), self.descend_speed_m_s, CONTACT_LIMIT_N,
               contact=True, angular_speed_rad_s=0.8)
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
    ``turns`` full turns (REPeat: 2; FLAIR: roll -4 pi), scooping pickup, lift.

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
        b.move("pickup", _pickup_arc(b.key, face, self.pickup_pitch_rad), 0.03, CONTACT_LIMIT_N, contact=True,
               angular_speed_rad_s=0.8)
        b.move("extract", [b.key.moved(pos=b.key.pos + [0, 0, self.approach_height_m + 0.02])], self.speed_m_s,
               EXTRACT_LIMIT_N)
        return self._plan(b.phases, food, plate)
