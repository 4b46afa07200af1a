"""The validation cases: every skill x robot x food placement (CLI ``validate --all``, benchmarks, tests)."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NotRequired, TypedDict

import skills
from skills import FoodItem, Plate

from .robot import Robot
from .validate import ValidationReport, validate

#: Food placements over the plate, (x m, y m, major-axis angle deg) in the plate frame: the centre
#: and three off-centre spots in different quadrants and orientations.
PLACEMENTS: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.0, 0.0),
    (0.04, 0.03, 40.0),
    (-0.04, -0.03, -70.0),
    (0.05, -0.04, 115.0),
)

class FoodSpec(TypedDict):
    """FoodItem arguments of a representative food (its place and angle come separately)."""

    food_class: str
    extent_m: tuple[float, float]
    height_m: float
    volume_m3: float
    bite_sized: NotRequired[bool]
    resting: NotRequired[str]


#: A representative food per skill (the situation each skill exists for).
FOOD_FOR_SKILL: dict[str, FoodSpec] = {
    "skewer": dict(food_class="banana", extent_m=(0.03, 0.028), height_m=0.012, volume_m3=8e-6, bite_sized=True),
    "scoop": dict(food_class="mashed_potato", extent_m=(0.04, 0.035), height_m=0.02, volume_m3=2.2e-5),
    "twirl": dict(food_class="spaghetti", extent_m=(0.06, 0.05), height_m=0.025, volume_m3=5e-5, bite_sized=False),
    "push_pos_x": dict(food_class="rice", extent_m=(0.04, 0.03), height_m=0.015, volume_m3=1.4e-5),
    "push_neg_x": dict(food_class="rice", extent_m=(0.04, 0.03), height_m=0.015, volume_m3=1.4e-5),
    "push_pos_y": dict(food_class="rice", extent_m=(0.04, 0.03), height_m=0.015, volume_m3=1.4e-5),
    "push_neg_y": dict(food_class="rice", extent_m=(0.04, 0.03), height_m=0.015, volume_m3=1.4e-5),
    "cut": dict(food_class="jello", extent_m=(0.06, 0.03), height_m=0.025, volume_m3=4.5e-5, bite_sized=False),
    "flip": dict(food_class="banana", extent_m=(0.03, 0.012), height_m=0.03, volume_m3=1e-5, resting="on_side"),
    # a ramekin of sauce (no class of its own: "unknown"), its surface 3 cm above the plate
    "dip": dict(food_class=skills.UNKNOWN_FOOD, extent_m=(0.05, 0.05), height_m=0.03, volume_m3=4e-5),
}


def food_at(skill: str, x: float, y: float, angle_deg: float) -> FoodItem:
    """The representative food item of a skill placed at (x, y) with its major axis at angle_deg."""
    spec = FOOD_FOR_SKILL.get(skill, FOOD_FOR_SKILL["skewer"])
    return FoodItem(centroid_m=(x, y, 0.0), major_axis_rad=math.radians(angle_deg), **spec)


@dataclass(frozen=True)
class MatrixCase:
    robot: str
    skill: str
    placement: tuple[float, float, float]
    report: ValidationReport


def plan_skill(skill: str, food: FoodItem, plate: Plate, neighbours: Sequence[FoodItem] = ()) -> skills.SkillPlan:
    """The skill's plan with parameters derived from the food (``for_food``; the plate's other
    items as ``neighbours``, for the skills that leave room around the item)."""
    return skills.get(skill).for_food(food, plate, neighbours=neighbours).plan(food, plate)


def validate_skill(robot: Robot, skill: str, food: FoodItem) -> ValidationReport:
    """Plan a skill for a food item on the robot's plate and validate it."""
    return validate(robot, plan_skill(skill, food, robot.plate))


def run_matrix(robot_list: list[Robot], skill_names: list[str] | None = None,
               placements=PLACEMENTS, progress=None) -> list[MatrixCase]:
    """Validate every skill at every placement on every robot. ``progress``: callable(case)."""
    out = []
    for r in robot_list:
        for s in skill_names or skills.available():
            for pl in placements:
                rep = validate_skill(r, s, food_at(s, *pl))
                case = MatrixCase(r.name, s, pl, rep)
                out.append(case)
                if progress:
                    progress(case)
    return out
