"""The skill interface, parameter checks and shared geometry of skills."""
from __future__ import annotations

import dataclasses
import enum
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .errors import ParameterError
from .food import FoodItem, Plate
from .geometry import tine_frame
from .plan import SkillPlan

DOWN = np.array([0.0, 0.0, -1.0])


@dataclass(frozen=True)
class Range:
    """Allowed values of one parameter: [lo, hi] in ``unit`` (``open_lo`` excludes lo)."""

    lo: float
    hi: float
    unit: str
    open_lo: bool = False

    def check(self, skill: str, name: str, value: Any) -> None:
        if value is None:
            return
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ParameterError(f"{skill}.{name} = {value!r} is not a number") from None
        ok = math.isfinite(v) and (v > self.lo if self.open_lo else v >= self.lo) and v <= self.hi
        if not ok:
            lo = f"({self.lo}" if self.open_lo else f"[{self.lo}"
            raise ParameterError(f"{skill}.{name} = {value!r} is outside {lo}, {self.hi}] {self.unit}")


class SkillKind(enum.StrEnum):
    """What a skill is for: bite acquisition, rearranging the food before it, or handling the
    bite on the fork after it (a dip in sauce).

    A ``StrEnum``, so a kind compares equal to its string and is written to JSON as one.
    """

    ACQUISITION = "acquisition"
    PRE_ACQUISITION = "pre_acquisition"
    POST_ACQUISITION = "post_acquisition"


@dataclass(frozen=True)
class Skill(ABC):
    """A feeding skill: a frozen dataclass of parameters plus :meth:`plan`.

    Subclasses set ``name``, ``kind`` (a :class:`SkillKind`) and ``RANGES``
    (parameter -> :class:`Range`), and implement :meth:`plan` and :meth:`for_food`. Geometric
    parameters left as ``None`` are derived from the food item when planning.
    """

    name: ClassVar[str] = ""
    kind: ClassVar[SkillKind]
    RANGES: ClassVar[dict[str, Range]] = {}

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            r = self.RANGES.get(f.name)
            if r is not None:
                r.check(self.name, f.name, getattr(self, f.name))
            v = getattr(self, f.name)
            if f.name.endswith("_xy") and v is not None:
                a = np.asarray(v, dtype=float)
                if a.shape != (2,) or not np.all(np.isfinite(a)):
                    raise ParameterError(f"{self.name}.{f.name} = {v!r} must be two finite numbers (x, y) in m")
                object.__setattr__(self, f.name, (float(a[0]), float(a[1])))

    @abstractmethod
    def plan(self, food: FoodItem, plate: Plate) -> SkillPlan:
        """The skill's SkillPlan for this food item on this plate (plate frame)."""

    @classmethod
    @abstractmethod
    def for_food(cls, food: FoodItem, plate: Plate, *, neighbours: Sequence[FoodItem] = ()) -> Skill:
        """Parameters derived from the food item, so that no hand-tuning is needed.

        ``neighbours`` are the plate's other items, for skills that must leave room around the
        item (the cut's piece needs somewhere to go); skills that do not look at them ignore them.
        """

    def params(self) -> dict:
        """Parameters as plain JSON values."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out

    def _plan(self, phases, food: FoodItem, plate: Plate) -> SkillPlan:
        return SkillPlan(self.name, tuple(phases), self.params(), plate, food.to_dict())


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise ParameterError(f"direction {v.tolist()} has zero length")
    return v / n


def xy3(xy, z: float) -> np.ndarray:
    return np.array([xy[0], xy[1], z], dtype=float)


def dir2(angle_rad: float) -> np.ndarray:
    return np.array([math.cos(angle_rad), math.sin(angle_rad), 0.0])


def frame_down(face_dir: np.ndarray) -> np.ndarray:
    """Utensil frame with the tines pointing down and the fork face normal along ``face_dir``
    (horizontal): pitching then tilts the tines toward ``face_dir``."""
    y = unit(np.array([face_dir[0], face_dir[1], 0.0]))
    x = np.cross(y, DOWN)  # so that z (down) x x = y
    return tine_frame(DOWN, x)


def half_extent_along(food: FoodItem, d) -> float:
    """Half the footprint's extent along the horizontal direction d, m (rectangle model)."""
    d = unit(np.asarray(d, dtype=float)[:2])
    m = food.major_axis
    n = np.array([-m[1], m[0]])
    L, W = food.extent_m
    return 0.5 * L * abs(float(d @ m)) + 0.5 * W * abs(float(d @ n))


def rim_distance(xy, d, plate: Plate) -> float:
    """Distance from plate-frame point xy along horizontal direction d to the rim, m."""
    c = np.asarray(xy, dtype=float)[:2]
    d = unit(np.asarray(d, dtype=float)[:2])
    b = float(c @ d)
    disc = b * b - float(c @ c) + plate.radius_m**2
    return -b + math.sqrt(max(disc, 0.0))


def free_run(xy, d, plate: Plate, neighbours: Sequence[FoodItem] = ()) -> float:
    """How far a point can move from plate-frame xy along horizontal direction d before it meets
    the rim or the footprint rectangle of one of ``neighbours``, m (0 if it starts inside one)."""
    c = np.asarray(xy, dtype=float)[:2]
    d = unit(np.asarray(d, dtype=float)[:2])
    run = rim_distance(c, d, plate)
    for nb in neighbours:
        m = nb.major_axis
        R = np.array([m, [-m[1], m[0]]])  # rows: the neighbour's axes
        o, v = R @ (c - nb.xy), R @ d
        half = np.asarray(nb.extent_m) / 2
        t_in, t_out = -math.inf, math.inf
        for k in range(2):  # slab test of the ray against the rectangle
            if abs(v[k]) < 1e-12:
                if abs(o[k]) > half[k]:
                    t_in, t_out = math.inf, -math.inf
                continue
            a, b = sorted(((-half[k] - o[k]) / v[k], (half[k] - o[k]) / v[k]))
            t_in, t_out = max(t_in, a), min(t_out, b)
        if t_in <= t_out and t_out >= 0:
            run = min(run, max(0.0, t_in))
    return run


def toward_robot(plate: Plate) -> np.ndarray:
    """(2,) unit direction, in the plate frame, from the plate centre toward the robot base."""
    p = plate.to_plate(np.zeros(3))[:2]
    n = np.linalg.norm(p)
    return p / n if n > 1e-9 else np.array([-1.0, 0.0])
