"""Pre-acquisition skills: push (+x, -x, +y, -y of the plate frame), cut and flip.

Push and flip are REPeat's own (the paper's "Action Space"); cut follows FLAIR's
parameterization (``reference/flair_skills.md``). Positions are in the plate frame.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from . import fork
from .acquisition import APPROACH_LIMIT_N, CONTACT_LIMIT_N, DIP_PITCH_RAD, EXTRACT_LIMIT_N, PLATE_CLEARANCE_M
from .base import Range, Skill, SkillKind, dir2, frame_down, free_run, half_extent_along, rim_distance, toward_robot, xy3
from .build import Key, PhaseBuilder
from .errors import ParameterError
from .food import FoodItem, Plate
from .plan import SkillPlan

#: Push stop: the phase ends when the F/T force magnitude crosses this (the food meets the wall
#: or another item; REPeat ends pushes on the F/T sensor). Sliding a 20-50 g item on silicone
#: takes ~0.1-0.3 N; pressing it against a wall rises to several N, so 3 N separates the two.
PUSH_END_FORCE_N = 3.0
#: Push safety limit, N (ADA's approach threshold range 15-20 N).
PUSH_LIMIT_N = 15.0
#: Gap kept between the fork and the item before a push or flip, m.
GAP_M = 0.012
#: Closest the tip may come to the rim's inner face, m.
RIM_MARGIN_M = 0.015
#: Horizontal reach of the blade (the tines and the head bar behind them, :data:`skills.fork.BLADE_LENGTH_M`)
#: at the cut's pitch (the row slopes 18 deg from the tip), m.
CUT_BLADE_REACH_M = fork.BLADE_LENGTH_M * math.sin(DIP_PITCH_RAD)
#: How far the tip goes past the far side of the item, m (FLAIR's 5 mm; the simulation needs
#: about a grid cell of blade beyond the food, or the far edge welds back around the tip).
CUT_TIP_OVERHANG_M = 0.005
#: Widest item cut straight across, m: what the blade spans with its tip 5 mm past the far side.
#: A wider item has a corner cut off instead, along a chord of :data:`CUT_CORNER_CHORD_M` (a
#: perceived footprint's rectangle stands a few mm proud of the real, rounded corner, so the
#: piece comes out smaller than the chord's triangle; a shorter chord leaves a crumb, and at the
#: loop's 6 mm grid a 26.5 mm chord's piece did not come off in simulation).
CUT_CHORD_MAX_M = CUT_BLADE_REACH_M - CUT_TIP_OVERHANG_M
CUT_CORNER_CHORD_M = CUT_CHORD_MAX_M


@dataclass(frozen=True)
class Push(Skill):
    """Push the item along a fixed plate-frame direction until the F/T force crosses
    ``end_force_n`` (the food met the wall or another item) or the planned distance ends.

    The fork stands upright behind the item (tines down, face toward the push) at plate height.

    Parameters:
        start_xy: where the tip goes down, m (default: behind the item, ``GAP_M`` from its edge).
        distance_m: planned push length, m (default: until the item's leading edge reaches the
            rim, the tip staying ``RIM_MARGIN_M`` inside it).
        height_m: tip height above the plate while pushing.
        speed_m_s: push speed (slow: the F/T stop must catch the wall).
        end_force_n: force that ends the push phase, N.
        limit_force_n: safety limit during the push, N.
    """

    kind: ClassVar[SkillKind] = SkillKind.PRE_ACQUISITION
    direction: ClassVar[tuple[float, float]] = (1.0, 0.0)
    RANGES: ClassVar[dict[str, Range]] = {
        "distance_m": Range(0.0, 0.3, "m", open_lo=True),
        "height_m": Range(0.001, 0.03, "m"),
        "approach_height_m": Range(0.02, 0.15, "m"),
        "speed_m_s": Range(0.005, 0.1, "m/s"),
        "end_force_n": Range(0.2, 14.0, "N"),
        "limit_force_n": Range(1.0, 30.0, "N"),
    }
    start_xy: tuple[float, float] | None = None
    distance_m: float | None = None
    height_m: float = 0.005
    approach_height_m: float = 0.05
    speed_m_s: float = 0.03
    end_force_n: float = PUSH_END_FORCE_N
    limit_force_n: float = PUSH_LIMIT_N

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.end_force_n >= self.limit_force_n:
            raise ParameterError(f"{self.name}.end_force_n = {self.end_force_n} must be below "
                                 f"limit_force_n = {self.limit_force_n} N")

    @classmethod
    def for_food(cls, food: FoodItem, plate: Plate, *, neighbours: Sequence[FoodItem] = ()) -> Push:
        d = np.array(cls.direction)
        h = half_extent_along(food, d)
        start = food.xy - d * (h + GAP_M)
        # An item already at the rim on the start side: the fork comes down as far out as the
        # rim allows (on the item's edge) rather than on the rim.
        r_max = plate.radius_m - RIM_MARGIN_M - 0.01
        if np.linalg.norm(start) > r_max:
            start = start * (r_max / np.linalg.norm(start))
        lead = rim_distance(food.xy, d, plate) - h  # leading edge -> rim
        gap = max(0.0, float((food.xy - start) @ d) - h)  # the fork travels this before it touches
        tip_room = rim_distance(start, d, plate) - RIM_MARGIN_M
        # Far enough to carry the leading edge 5 mm into the rim: the F/T stop (end_force_n)
        # ends the push where the food meets the wall (it used to stop 7 mm short of it).
        dist = float(np.clip(min(gap + lead + 0.005, tip_room), 0.01, 0.3))
        return cls(start_xy=tuple(start), distance_m=dist)

    def plan(self, food: FoodItem, plate: Plate) -> SkillPlan:
        if self.start_xy is None or self.distance_m is None:
            derived = self.for_food(food, plate)
            return dataclasses.replace(self, start_xy=self.start_xy or derived.start_xy,
                                       distance_m=self.distance_m or derived.distance_m).plan(food, plate)
        d = np.array(self.direction)
        a = np.asarray(self.start_xy)
        e = a + d * self.distance_m
        F = frame_down(d)
        down = Key(xy3(a, 0.0), F).over_plate(a[0], a[1], self.height_m)
        k0 = down.moved(pos=down.pos + [0, 0, self.approach_height_m])
        b = PhaseBuilder(k0)
        b.move("approach", [down], 0.06, APPROACH_LIMIT_N)
        b.move("push", [down.over_plate(e[0], e[1], self.height_m)], self.speed_m_s, self.limit_force_n,
               end_force_n=self.end_force_n, contact=True)
        b.move("retreat", [b.key.moved(pos=b.key.pos - np.append(d, 0) * 0.01 + [0, 0, self.approach_height_m])], 0.06,
               APPROACH_LIMIT_N)
        return self._plan(b.phases, food, plate)


@dataclass(frozen=True)
class PushPosX(Push):
    """Push along the plate frame's +x."""

    name: ClassVar[str] = "push_pos_x"
    direction: ClassVar[tuple[float, float]] = (1.0, 0.0)


@dataclass(frozen=True)
class PushNegX(Push):
    """Push along the plate frame's -x."""

    name: ClassVar[str] = "push_neg_x"
    direction: ClassVar[tuple[float, float]] = (-1.0, 0.0)


@dataclass(frozen=True)
class PushPosY(Push):
    """Push along the plate frame's +y."""

    name: ClassVar[str] = "push_pos_y"
    direction: ClassVar[tuple[float, float]] = (0.0, 1.0)


@dataclass(frozen=True)
class PushNegY(Push):
    """Push along the plate frame's -y."""

    name: ClassVar[str] = "push_neg_y"
    direction: ClassVar[tuple[float, float]] = (0.0, -1.0)


@dataclass(frozen=True)
class Cut(Skill):
    """Cut (FLAIR): utensil pitch 0.4 pi and roll +pi/2 so the tines stand on their side as a
    blade along the cut line; a swift stroke down to the plate; roll +pi/8 ("tilt") and a 2 cm
    flick along the tool's +y that separates the pieces; retreat 3.5 cm up.

    Where this differs from FLAIR, and why: FLAIR adds 25 deg to the cut's yaw for the incline of
    its curved tines on their side; this fork model's tines are straight (the MuJoCo utensil, the
    MPM fork), so the blade already lies along the cut line and the correction would turn it off
    it. FLAIR tilts, then flicks; here the tilt and the flick are one motion, the motion the
    simulated cut was validated with (the cut's separation in MPM, on which REPeat's cut gain
    rests). FLAIR presses 9 mm below the surface of its compliant silicone plate; here
    ``depth_below_plate_m`` does that when asked (up to FLAIR's 9 mm) and is 0 by default, the fork
    2 mm above a rigid plate, which the kinematic validation would otherwise count as a collision.

    Parameters:
        point_xy: a point on the cut line, m (default: ``piece_length_m`` in from the item's end
            with more room to the rim, so that the flick has somewhere to put the piece; when
            both ends have about as much room (within 5 mm), the end nearest the robot, FLAIR's
            "85 px from the end nearest the robot"; the middle of
            an item shorter than two pieces). An item wider than the blade reaches
            (:data:`CUT_CHORD_MAX_M`) has a corner cut off instead: the point is the middle of a
            :data:`CUT_CORNER_CHORD_M` chord at 45 deg across the corner with the most room.
        line_angle_rad: direction of the cut line (default: perpendicular to the major axis,
            or along the corner's chord).
        blade_reach_m: how far along the line the tip goes past the point (default: the item's
            half width, or the corner chord's half, + 5 mm, so the tines span the item).
        depth_below_plate_m: how far the tip presses below the plate surface (FLAIR: 0.009 m on
            its compliant silicone plate; 0 by default for a rigid validation).
        piece_length_m: target piece length along the major axis, m.
        approach_height_m: hover height above the item's top (FLAIR: 3 cm).
        cut_speed_m_s: the swift downward stroke.
    """

    name: ClassVar[str] = "cut"
    kind: ClassVar[SkillKind] = SkillKind.PRE_ACQUISITION
    RANGES: ClassVar[dict[str, Range]] = {
        "line_angle_rad": Range(-2 * math.pi, 2 * math.pi, "rad"),
        "blade_reach_m": Range(0.005, 0.04, "m"),
        "depth_below_plate_m": Range(0.0, 0.009, "m"),
        "piece_length_m": Range(0.01, 0.06, "m"),
        "approach_height_m": Range(0.01, 0.15, "m"),
        "cut_speed_m_s": Range(0.01, 0.3, "m/s"),
        "tilt_rad": Range(0.0, math.pi / 4, "rad"),
        "flick_m": Range(0.0, 0.04, "m"),
    }
    point_xy: tuple[float, float] | None = None
    line_angle_rad: float | None = None
    blade_reach_m: float | None = None
    depth_below_plate_m: float = 0.0
    piece_length_m: float = 0.025
    approach_height_m: float = 0.03
    cut_speed_m_s: float = 0.1
    tilt_rad: float = math.pi / 8
    flick_m: float = 0.02

    @classmethod
    def for_food(cls, food: FoodItem, plate: Plate, piece_length_m: float = 0.025, *,
                 neighbours: Sequence[FoodItem] = ()) -> Cut:
        L, W = food.extent_m
        if W > CUT_CHORD_MAX_M:
            return cls._corner_cut(food, plate, piece_length_m, neighbours)
        m = food.major_axis[:2]
        near = m if float(m @ toward_robot(plate)) > 0 else -m
        # An end against the rim or a neighbour leaves the flick nowhere to go (in simulation
        # the piece went over the rim, or stayed pressed against the neighbour): prefer the end
        # with clearly more room.
        room = [free_run(food.xy + e * L / 2, e, plate, neighbours) for e in (near, -near)]
        if room[1] > room[0] + 0.005:
            near = -near
        if L < 2 * piece_length_m:
            p = food.xy
        else:
            p = food.xy + near * (L / 2 - piece_length_m)
        return cls(point_xy=tuple(p), line_angle_rad=food.major_axis_rad + math.pi / 2,
                   blade_reach_m=float(np.clip(W / 2 + CUT_TIP_OVERHANG_M, 0.005, 0.04)), piece_length_m=piece_length_m)

    @classmethod
    def _corner_cut(cls, food: FoodItem, plate: Plate, piece_length_m: float, neighbours: Sequence[FoodItem]) -> Cut:
        """An item wider than the blade: no stroke across it parts anything, so cut a corner of
        its footprint rectangle off, along a chord the blade spans (:data:`CUT_CORNER_CHORD_M`), at
        45 deg to both sides. The corner is the one whose piece the flick can carry furthest
        before the rim or a neighbour; within 5 mm, the one nearest the robot."""
        L, W = food.extent_m
        m = food.major_axis[:2]
        w = np.array([-m[1], m[0]])
        leg = CUT_CORNER_CHORD_M / math.sqrt(2.0)
        best = None
        for s1 in (1.0, -1.0):
            for s2 in (1.0, -1.0):
                corner = food.xy + s1 * m * L / 2 + s2 * w * W / 2
                out = (s1 * m + s2 * w) / math.sqrt(2.0)
                piece = corner - out * leg * math.sqrt(2.0) / 3  # the triangle's centroid
                room = free_run(corner, out, plate, neighbours)
                near = float(piece @ toward_robot(plate))
                key = (round(room / 0.005), near)
                if best is None or key > best[0]:
                    best = (key, corner, out, s1, s2)
        assert best is not None
        _, corner, out, s1, s2 = best
        mid = corner - out * leg / math.sqrt(2.0)  # the chord's midpoint
        d = s1 * m - s2 * w  # along the chord
        return cls(point_xy=tuple(mid), line_angle_rad=math.atan2(d[1], d[0]),
                   blade_reach_m=CUT_CORNER_CHORD_M / 2 + CUT_TIP_OVERHANG_M, piece_length_m=piece_length_m)

    def plan(self, food: FoodItem, plate: Plate) -> SkillPlan:
        if self.point_xy is None or self.line_angle_rad is None or self.blade_reach_m is None:
            d = self.for_food(food, plate, self.piece_length_m)
            return dataclasses.replace(
                self, point_xy=self.point_xy or d.point_xy,
                line_angle_rad=d.line_angle_rad if self.line_angle_rad is None else self.line_angle_rad,
                blade_reach_m=self.blade_reach_m or d.blade_reach_m).plan(food, plate)
        line = dir2(self.line_angle_rad)[:2]
        # The side of the line away from the robot: the arm reaches over the item, not around it.
        line = line if float(line @ toward_robot(plate)) <= 0 else -line
        F = frame_down(line)
        top = food.centroid_m[2] + food.height_m
        # At pitch 0.4 pi the tines slope down along the line, so the tip leads the blade: put
        # it past the point by the reach, the blade then spans the item back along the line.
        tip = np.asarray(self.point_xy) + line * self.blade_reach_m
        k0 = Key(xy3(tip, 0.0), F, pitch=DIP_PITCH_RAD, roll=math.pi / 2)
        bottom = k0.over_plate(tip[0], tip[1], PLATE_CLEARANCE_M - self.depth_below_plate_m)
        above = k0.over_plate(tip[0], tip[1], top + 0.005)
        k0 = above.moved(pos=above.pos + [0, 0, self.approach_height_m])
        b = PhaseBuilder(k0)
        b.move("approach", [above], 0.06, APPROACH_LIMIT_N, angular_speed_rad_s=0.8)
        press = max(0.0, self.depth_below_plate_m - PLATE_CLEARANCE_M)
        b.move("cut", [bottom], self.cut_speed_m_s, CONTACT_LIMIT_N, contact=True, plate_press_m=press)
        n = np.array([-line[1], line[0], 0.0])  # across the cut line: the flick direction
        out = np.asarray(self.point_xy) - food.xy
        if float(n[:2] @ out) < 0 and float(np.linalg.norm(out)) > 1e-6:
            n = -n  # move the piece away from the rest of the item, which separates them
        flick_xy = b.key.pos[:2] + n[:2] * self.flick_m
        flicked = b.key.moved(roll=math.pi / 2 + self.tilt_rad).over_plate(flick_xy[0], flick_xy[1], PLATE_CLEARANCE_M + 0.002)
        # The flick starts where the stroke ended, pressed into the plate, and rises from there.
        b.move("flick", [flicked], 0.05, CONTACT_LIMIT_N, contact=True, angular_speed_rad_s=0.8, plate_press_m=press)
        b.move("retreat", [b.key.moved(pos=b.key.pos + [0, 0, 0.035])], 0.06, EXTRACT_LIMIT_N)
        return self._plan(b.phases, food, plate)


@dataclass(frozen=True)
class Flip(Skill):
    """Flip (REPeat): tines beside the item, parallel to its major axis (utensil pitched to
    0.4 pi so the fork lies almost flat, face up, like a spatula), then a quick move perpendicular
    to the major axis and slightly upward that slides under the item and turns it over.

    The fork's row of tines is symmetric, so it can sweep either way across its row.

    Parameters:
        start_xy: tip start beside the item, m (default: the side with more room to the rim).
        tine_dir_rad: direction the tines point, along the major axis (default: the sign that
            points them outward, keeping the neck and hub over the plate, not over the rim).
        sweep_dir_rad: sweep direction, perpendicular to the tines (default: toward the item
            from the roomier side).
        sweep_m: travel across the major axis, m (default: the item's width + 2 cm).
        lift_m: rise during the sweep, m ("slightly upward").
        sweep_speed_m_s: the quick move.
    """

    name: ClassVar[str] = "flip"
    kind: ClassVar[SkillKind] = SkillKind.PRE_ACQUISITION
    RANGES: ClassVar[dict[str, Range]] = {
        "sweep_m": Range(0.01, 0.12, "m"),
        "lift_m": Range(0.0, 0.05, "m"),
        "sweep_speed_m_s": Range(0.02, 0.4, "m/s"),
        "approach_height_m": Range(0.02, 0.15, "m"),
        "pitch_rad": Range(0.8, math.pi / 2, "rad"),
    }
    start_xy: tuple[float, float] | None = None
    tine_dir_rad: float | None = None
    sweep_dir_rad: float | None = None
    sweep_m: float | None = None
    lift_m: float = 0.015
    sweep_speed_m_s: float = 0.15
    approach_height_m: float = 0.05
    pitch_rad: float = DIP_PITCH_RAD

    @classmethod
    def for_food(cls, food: FoodItem, plate: Plate, *, neighbours: Sequence[FoodItem] = ()) -> Flip:
        m = food.major_axis[:2]
        out = food.xy if np.linalg.norm(food.xy) > 0.01 else -toward_robot(plate)
        m = m if float(m @ out) >= 0 else -m
        n = np.array([-m[1], m[0]])
        W = food.extent_m[1]
        # s: sweep direction; the fork starts on the -s side of the item, the side with more room
        starts = [(float(plate.radius_m - np.linalg.norm(food.xy - s * (W / 2 + GAP_M))), food.xy - s * (W / 2 + GAP_M), s)
                  for s in (n, -n)]
        _, start, s = max(starts, key=lambda c: c[0])
        return cls(start_xy=tuple(start), tine_dir_rad=math.atan2(m[1], m[0]), sweep_dir_rad=math.atan2(s[1], s[0]),
                   sweep_m=float(np.clip(W + 0.02, 0.01, 0.12)))

    def plan(self, food: FoodItem, plate: Plate) -> SkillPlan:
        if None in (self.start_xy, self.tine_dir_rad, self.sweep_dir_rad, self.sweep_m):
            d = self.for_food(food, plate)
            pick = lambda mine, derived: derived if mine is None else mine  # noqa: E731
            return dataclasses.replace(self, start_xy=pick(self.start_xy, d.start_xy),
                                       tine_dir_rad=pick(self.tine_dir_rad, d.tine_dir_rad),
                                       sweep_dir_rad=pick(self.sweep_dir_rad, d.sweep_dir_rad),
                                       sweep_m=pick(self.sweep_m, d.sweep_m)).plan(food, plate)
        assert self.sweep_dir_rad is not None and self.tine_dir_rad is not None  # derived above
        s = dir2(self.sweep_dir_rad)
        # Pitching tilts the tines toward the frame's face normal: make that the tine direction.
        F = frame_down(dir2(self.tine_dir_rad))
        a = np.asarray(self.start_xy)
        down = Key(xy3(a, 0.0), F, pitch=self.pitch_rad).over_plate(a[0], a[1], PLATE_CLEARANCE_M)
        k0 = down.moved(pos=down.pos + [0, 0, self.approach_height_m])
        b = PhaseBuilder(k0)
        b.move("approach", [down], 0.06, APPROACH_LIMIT_N)
        b.move("sweep", [down.moved(pos=down.pos + s * self.sweep_m + [0, 0, self.lift_m])], self.sweep_speed_m_s,
               CONTACT_LIMIT_N, contact=True)
        b.move("retreat", [b.key.moved(pos=b.key.pos + [0, 0, self.approach_height_m])], 0.06, EXTRACT_LIMIT_N)
        return self._plan(b.phases, food, plate)
