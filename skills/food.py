"""The food item and plate types every package of the project uses.

Pure numpy: nothing here knows a simulator, a camera or a robot.

Frames. The *plate frame* is z-up with its origin at the plate centre on the plate's top
surface (ARCHITECTURE.md). A :class:`Plate` also records where that frame sits in the robot
base frame (``center_m``, ``yaw_rad``), so a plan written in the plate frame can be placed on
any embodiment.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .errors import ParameterError

#: The ten soft-diet foods of the REPeat paper ("Food Selection").
FOOD_CLASSES: tuple[str, ...] = (
    "jello",
    "tofu",
    "mashed_potato",
    "avocado",
    "oatmeal",
    "rice",
    "red_velvet_cake",
    "banana",
    "spaghetti",
    "mac_and_cheese",
)

#: The class of a food perception sees but cannot place among :data:`FOOD_CLASSES` (a real plate
#: holds foods the ten classes do not cover). Such an item has a mask and geometry but no
#: skills, predictions or simulation preset of its own; the REPeat loop does not plan it.
UNKNOWN_FOOD = "unknown"

Environment = Literal["isolated", "wall"]
Resting = Literal["flat", "on_side"]
ENVIRONMENTS: tuple[str, ...] = ("isolated", "wall")
RESTING: tuple[str, ...] = ("flat", "on_side")


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{name} = {value!r} is not a finite number")
    return v


@dataclass(frozen=True)
class Plate:
    """A round plate with a rim (the paper's non-slip silicone plate).

    Attributes:
        radius_m: inner radius of the flat eating surface, m (> 0).
        rim_height_m: height of the rim above the plate's top surface, m (>= 0).
        center_m: plate-frame origin (plate centre, top surface) in the robot base frame, m, (3,).
        yaw_rad: rotation of the plate frame about the base z axis, rad.
    """

    radius_m: float = 0.11
    rim_height_m: float = 0.02
    center_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        r = _finite("Plate.radius_m", self.radius_m)
        h = _finite("Plate.rim_height_m", self.rim_height_m)
        if r <= 0:
            raise ParameterError(f"Plate.radius_m = {r} must be > 0 m")
        if h < 0:
            raise ParameterError(f"Plate.rim_height_m = {h} must be >= 0 m")
        c = tuple(_finite("Plate.center_m", v) for v in self.center_m)
        if len(c) != 3:
            raise ParameterError(f"Plate.center_m must have 3 values, got {len(c)}")
        object.__setattr__(self, "center_m", c)
        _finite("Plate.yaw_rad", self.yaw_rad)

    def rotation(self) -> np.ndarray:
        """(3, 3) rotation of the plate frame in the base frame."""
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def to_base(self, points_m: np.ndarray) -> np.ndarray:
        """Plate-frame points (..., 3) -> base-frame points (..., 3), m."""
        p = np.asarray(points_m, dtype=float)
        return p @ self.rotation().T + np.asarray(self.center_m)

    def to_plate(self, points_m: np.ndarray) -> np.ndarray:
        """Base-frame points (..., 3) -> plate-frame points (..., 3), m."""
        p = np.asarray(points_m, dtype=float)
        return (p - np.asarray(self.center_m)) @ self.rotation()

    def wall_distance(self, xy_m: np.ndarray) -> np.ndarray:
        """Distance from plate-frame points (..., 2 or 3) to the rim, m (negative outside)."""
        p = np.asarray(xy_m, dtype=float)
        return self.radius_m - np.linalg.norm(p[..., :2], axis=-1)

    def with_pose(self, center_m: tuple[float, float, float], yaw_rad: float = 0.0) -> Plate:
        """The same plate placed elsewhere in the base frame."""
        return Plate(self.radius_m, self.rim_height_m, tuple(center_m), yaw_rad)  # type: ignore[arg-type]

    def to_dict(self) -> dict:
        return {
            "radius_m": self.radius_m,
            "rim_height_m": self.rim_height_m,
            "center_m": list(self.center_m),
            "yaw_rad": self.yaw_rad,
        }

    @classmethod
    def from_dict(cls, d: dict) -> Plate:
        return cls(float(d["radius_m"]), float(d["rim_height_m"]), tuple(d["center_m"]), float(d["yaw_rad"]))


@dataclass(frozen=True)
class FoodItem:
    """One food item on the plate, as perception derives it from its mask and depth.

    Attributes:
        food_class: one of :data:`FOOD_CLASSES`, or :data:`UNKNOWN_FOOD`.
        centroid_m: (x, y, z) of the item's footprint centre in the plate frame, m; z is the
            plate surface under the item (0 for a flat plate).
        major_axis_rad: angle of the footprint's long side from the plate x axis, rad,
            wrapped to (-pi/2, pi/2] (``cv2.minAreaRect`` convention after FLAIR).
        extent_m: (length, width) of the footprint's minimum-area rectangle, m, length >= width.
        height_m: mean height above the plate, m.
        volume_m3: mean height x footprint area, m^3.
        environment: "isolated" or "wall" (near the rim or another item).
        bite_sized: whether the item is a bite: volume at least the minimum and footprint long side
            under FLAIR's maximum (perception.classifiers).
        resting: "flat" or "on_side" (e.g. a banana slice standing on its edge).
        item_id: index of the item on its plate, for reports.
    """

    food_class: str
    centroid_m: tuple[float, float, float]
    major_axis_rad: float = 0.0
    extent_m: tuple[float, float] = (0.03, 0.03)
    height_m: float = 0.02
    volume_m3: float = 1.8e-5
    environment: str = "isolated"
    bite_sized: bool = True
    resting: str = "flat"
    item_id: int = 0

    def __post_init__(self) -> None:
        if self.food_class not in FOOD_CLASSES and self.food_class != UNKNOWN_FOOD:
            raise ParameterError(
                f"FoodItem.food_class = {self.food_class!r} is not a known food; allowed: {', '.join(FOOD_CLASSES)}, "
                f"or {UNKNOWN_FOOD!r}"
            )
        c = tuple(_finite("FoodItem.centroid_m", v) for v in self.centroid_m)
        if len(c) == 2:
            c = (c[0], c[1], 0.0)
        if len(c) != 3:
            raise ParameterError(f"FoodItem.centroid_m must have 2 or 3 values, got {len(c)}")
        object.__setattr__(self, "centroid_m", c)
        a = _finite("FoodItem.major_axis_rad", self.major_axis_rad)
        # Wrap to (-pi/2, pi/2]: an axis, not a direction.
        a = math.pi / 2 - ((math.pi / 2 - a) % math.pi)
        object.__setattr__(self, "major_axis_rad", a)
        e = tuple(_finite("FoodItem.extent_m", v) for v in self.extent_m)
        if len(e) != 2 or min(e) <= 0:
            raise ParameterError(f"FoodItem.extent_m = {self.extent_m!r} must be two lengths > 0 m")
        object.__setattr__(self, "extent_m", (max(e), min(e)))
        if _finite("FoodItem.height_m", self.height_m) <= 0:
            raise ParameterError(f"FoodItem.height_m = {self.height_m} must be > 0 m")
        if _finite("FoodItem.volume_m3", self.volume_m3) <= 0:
            raise ParameterError(f"FoodItem.volume_m3 = {self.volume_m3} must be > 0 m^3")
        if self.environment not in ENVIRONMENTS:
            raise ParameterError(
                f"FoodItem.environment = {self.environment!r}; allowed: {', '.join(ENVIRONMENTS)}"
            )
        if self.resting not in RESTING:
            raise ParameterError(f"FoodItem.resting = {self.resting!r}; allowed: {', '.join(RESTING)}")
        object.__setattr__(self, "bite_sized", bool(self.bite_sized))

    @property
    def xy(self) -> np.ndarray:
        """(2,) footprint centre in the plate frame, m."""
        return np.array(self.centroid_m[:2])

    @property
    def major_axis(self) -> np.ndarray:
        """(2,) unit vector along the major axis in the plate frame."""
        return np.array([math.cos(self.major_axis_rad), math.sin(self.major_axis_rad)])

    def to_dict(self) -> dict:
        return {
            "food_class": self.food_class,
            "centroid_m": list(self.centroid_m),
            "major_axis_rad": self.major_axis_rad,
            "extent_m": list(self.extent_m),
            "height_m": self.height_m,
            "volume_m3": self.volume_m3,
            "environment": self.environment,
            "bite_sized": self.bite_sized,
            "resting": self.resting,
            "item_id": self.item_id,
        }

    @classmethod
    def from_dict(cls, d: dict) -> FoodItem:
        return cls(
            food_class=d["food_class"],
            centroid_m=tuple(d["centroid_m"]),
            major_axis_rad=float(d["major_axis_rad"]),
            extent_m=tuple(d["extent_m"]),
            height_m=float(d["height_m"]),
            volume_m3=float(d["volume_m3"]),
            environment=d["environment"],
            bite_sized=bool(d["bite_sized"]),
            resting=d.get("resting", "flat"),
            item_id=int(d.get("item_id", 0)),
        )
