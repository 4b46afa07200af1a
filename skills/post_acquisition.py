"""Skills after a bite is on the fork and before it is carried to the mouth: the dip.

Numbers follow empriselab/FLAIR ``skill_library.py`` at commit 5004223 and
empriselab/feeding-deployment ``actions/flair/food_manipulation_skill_library.py``
(``reference/flair_skills.md``). Positions are in the plate frame (z = 0 on the plate's top
surface).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .acquisition import APPROACH_LIMIT_N, CONTACT_LIMIT_N, EXTRACT_LIMIT_N, PLATE_CLEARANCE_M
from .base import Range, Skill, SkillKind, frame_down, toward_robot, xy3
from .build import Key, PhaseBuilder
from .food import FoodItem, Plate
from .plan import SkillPlan

#: feeding-deployment's dip: the wrist's dip preset there pitches the tines to 0.3 pi (FLAIR's
#: own "dip" preset is 0.4 pi, the angle of its scooping pickup), and the tip goes 0.02 m into
#: the sauce (``dipping_depth``, "between 0.02 and 0.05"; its preferences offer 0.01 and 0.03).
DIP_SKILL_PITCH_RAD = 0.3 * math.pi
DIP_DEPTH_M = 0.02


@dataclass(frozen=True)
class Dip(Skill):
    """Dip: with a bite on the fork, tines pitched toward the person (away from the robot),
    move above the sauce, down until the tip is ``depth_m`` below the sauce's surface, and back
    up. FLAIR and feeding-deployment dip the same way (above, straight down, straight up); the
    wrist holds its dip pitch throughout.

    The sauce is a :class:`FoodItem` (its class is usually ``"unknown"``: sauces are not among
    the ten foods): its centroid and height say where its surface is (a ramekin of dip, a
    puddle on the plate). The tip never goes below ``PLATE_CLEARANCE_M`` above the plate.

    Parameters:
        point_xy: dip point, m (default: the sauce's centroid).
        depth_m: how far below the sauce's surface the tip goes (feeding-deployment: 0.02 m,
            range 0.01-0.05 m).
        dip_pitch_rad: utensil pitch while dipping (feeding-deployment 0.3 pi; FLAIR's preset
            0.4 pi).
        approach_height_m: hover height above the sauce's surface (FLAIR: 5 cm).
        descend_speed_m_s, speed_m_s: tip speeds in the sauce and in free space.
    """

    name: ClassVar[str] = "dip"
    kind: ClassVar[SkillKind] = SkillKind.POST_ACQUISITION
    RANGES: ClassVar[dict[str, Range]] = {
        "depth_m": Range(0.01, 0.05, "m"),
        "dip_pitch_rad": Range(0.0, math.pi / 2, "rad"),
        "approach_height_m": Range(0.02, 0.15, "m"),
        "descend_speed_m_s": Range(0.005, 0.2, "m/s"),
        "speed_m_s": Range(0.01, 0.3, "m/s"),
    }
    point_xy: tuple[float, float] | None = None
    depth_m: float = DIP_DEPTH_M
    dip_pitch_rad: float = DIP_SKILL_PITCH_RAD
    approach_height_m: float = 0.05
    descend_speed_m_s: float = 0.03
    speed_m_s: float = 0.08

    @classmethod
    def for_food(cls, food: FoodItem, plate: Plate, *, neighbours: Sequence[FoodItem] = ()) -> Dip:
        # A shallow puddle: no deeper than the sauce above the plate clearance.
        depth = min(DIP_DEPTH_M, max(0.01, food.height_m - PLATE_CLEARANCE_M))
        return cls(point_xy=tuple(food.xy), depth_m=depth)

    def plan(self, food: FoodItem, plate: Plate) -> SkillPlan:
        xy = np.asarray(self.point_xy if self.point_xy is not None else food.xy, dtype=float)
        surface = food.centroid_m[2] + food.height_m
        # The bite sits on the tines' face: the face looks away from the robot, toward the
        # person, as it does when the bite is carried on.
        face = -toward_robot(plate)
        k0 = Key(xy3(xy, surface + self.approach_height_m), frame_down(face), pitch=self.dip_pitch_rad)
        floor = k0.over_plate(xy[0], xy[1], PLATE_CLEARANCE_M).pos[2]
        z_in = max(surface - self.depth_m, floor)
        b = PhaseBuilder(k0)
        b.move("approach", [k0.moved(pos=xy3(xy, max(surface + 0.01, z_in)))], self.speed_m_s, APPROACH_LIMIT_N)
        b.move("dip", [k0.moved(pos=xy3(xy, z_in))], self.descend_speed_m_s, CONTACT_LIMIT_N, contact=True)
        b.move("extract", [k0], self.speed_m_s, EXTRACT_LIMIT_N)
        return self._plan(b.phases, food, plate)
