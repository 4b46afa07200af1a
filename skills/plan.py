"""``SkillPlan``: THE trajectory type of the project.

A plan is an ordered tuple of :class:`Phase` objects (approach, contact, extract, retreat ...).
Each phase is a time series of utensil-tip poses in the plate frame plus utensil pitch/roll
targets, and carries the phase's stop conditions:

* ``end_force_n`` — a force threshold that ENDS the phase (a push ends when the food meets the
  wall or another item); ``None`` when the phase runs to its last sample;
* ``limit_force_n`` — a force above which the phase is a safety fault (always given: safety
  values have no silent default).

Robots turn a plan into joint motion, the MPM engine drives its fork SDF with it, the hardware
bridge streams it and applies the same stop conditions. Nobody else defines a trajectory type.

Times are seconds from the start of the plan, strictly increasing across the whole plan. Tip
orientation quaternions are (w, x, y, z) of the tip frame described in :mod:`skills.geometry`.
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import PlanFormatError
from .food import Plate
from .geometry import slerp

#: Version of the JSON layout written by :meth:`SkillPlan.to_json`.
PLAN_SCHEMA_VERSION = 1


def _array(name: str, value: Any, shape_tail: tuple[int, ...]) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.ndim != 1 + len(shape_tail) or a.shape[1:] != shape_tail:
        want = "(T" + "".join(f", {d}" for d in shape_tail) + ")"
        raise PlanFormatError(f"{name} must have shape {want}, got {a.shape}")
    bad = np.argwhere(~np.isfinite(a.reshape(a.shape[0], -1)))
    if bad.size:
        raise PlanFormatError(f"{name} has a non-finite value (NaN or inf) at index {int(bad[0, 0])}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Phase:
    """One phase of a skill.

    Attributes:
        name: e.g. "approach", "contact", "extract", "retreat".
        t_s: (T,) sample times from the plan start, s, strictly increasing.
        tip_pos_m: (T, 3) utensil-tip positions in the plate frame, m.
        tip_quat: (T, 4) tip orientations in the plate frame, (w, x, y, z).
        pitch_rad: (T,) utensil pitch-joint targets, rad, within +-pi/2.
        roll_rad: (T,) utensil roll-joint targets, rad (continuous joint).
        limit_force_n: force magnitude at the F/T sensor above which the phase is a safety
            fault, N (> 0).
        end_force_n: force magnitude that ends the phase early, N, or None.
        contact: True for phases in which the tip must follow its path closely (food contact):
            robots check tip-path deviation there.
        plate_press_m: None, or how far the phase presses the tines below the plate surface at
            its deepest, m (>= 0; a cut's stroke into FLAIR's compliant silicone plate). Robots
            accept tine-plate penetration up to this press in the phase, and no more; the MPM
            plate, rigid to the food but not to the fork, lets the simulated blade go on down
            until its whole lower edge reaches the plate (``mpm.Scene.add_fork``).
    """

    name: str
    t_s: np.ndarray
    tip_pos_m: np.ndarray
    tip_quat: np.ndarray
    pitch_rad: np.ndarray
    roll_rad: np.ndarray
    limit_force_n: float
    end_force_n: float | None = None
    contact: bool = False
    plate_press_m: float | None = None

    def __post_init__(self) -> None:
        n = self.name
        t = _array(f"phase {n!r} t_s", self.t_s, ())
        if t.shape[0] < 1:
            raise PlanFormatError(f"phase {n!r} has no samples")
        d = np.diff(t)
        if np.any(d <= 0):
            i = int(np.argmax(d <= 0)) + 1
            raise PlanFormatError(
                f"phase {n!r} t_s is not strictly increasing at index {i} ({t[i - 1]!r} -> {t[i]!r})"
            )
        T = t.shape[0]
        pos = _array(f"phase {n!r} tip_pos_m", self.tip_pos_m, (3,))
        q = np.array(_array(f"phase {n!r} tip_quat", self.tip_quat, (4,)))
        pitch = _array(f"phase {n!r} pitch_rad", self.pitch_rad, ())
        roll = _array(f"phase {n!r} roll_rad", self.roll_rad, ())
        for label, arr in (("tip_pos_m", pos), ("tip_quat", q), ("pitch_rad", pitch), ("roll_rad", roll)):
            if arr.shape[0] != T:
                raise PlanFormatError(f"phase {n!r} {label} has {arr.shape[0]} samples, t_s has {T}")
        norms = np.linalg.norm(q, axis=1)
        if np.any(norms < 1e-6):
            raise PlanFormatError(f"phase {n!r} tip_quat has a zero quaternion at index {int(np.argmax(norms < 1e-6))}")
        if not np.allclose(norms, 1.0, atol=1e-9):
            q = q / norms[:, None]
        q.setflags(write=False)
        if not (isinstance(self.limit_force_n, (int, float)) and math.isfinite(self.limit_force_n) and self.limit_force_n > 0):
            raise PlanFormatError(f"phase {n!r} limit_force_n = {self.limit_force_n!r} must be a finite force > 0 N")
        if self.end_force_n is not None:
            e = self.end_force_n
            if not (math.isfinite(e) and 0 < e < self.limit_force_n):
                raise PlanFormatError(
                    f"phase {n!r} end_force_n = {e!r} must be > 0 N and below limit_force_n = {self.limit_force_n} N"
                )
        for k, v in (("t_s", t), ("tip_pos_m", pos), ("tip_quat", q), ("pitch_rad", pitch), ("roll_rad", roll)):
            object.__setattr__(self, k, v)
        object.__setattr__(self, "limit_force_n", float(self.limit_force_n))
        if self.end_force_n is not None:
            object.__setattr__(self, "end_force_n", float(self.end_force_n))
        object.__setattr__(self, "contact", bool(self.contact))
        if self.plate_press_m is not None:
            pp = self.plate_press_m
            if not (isinstance(pp, (int, float)) and math.isfinite(pp) and pp >= 0):
                raise PlanFormatError(f"phase {n!r} plate_press_m = {pp!r} must be None or a depth >= 0 m")
            object.__setattr__(self, "plate_press_m", float(pp))

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "contact": self.contact,
            "limit_force_n": self.limit_force_n,
            "end_force_n": self.end_force_n,
            "plate_press_m": self.plate_press_m,
            "t_s": self.t_s.tolist(),
            "tip_pos_m": self.tip_pos_m.tolist(),
            "tip_quat": self.tip_quat.tolist(),
            "pitch_rad": self.pitch_rad.tolist(),
            "roll_rad": self.roll_rad.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> Phase:
        try:
            return cls(
                name=str(d["name"]),
                t_s=d["t_s"],
                tip_pos_m=d["tip_pos_m"],
                tip_quat=d["tip_quat"],
                pitch_rad=d["pitch_rad"],
                roll_rad=d["roll_rad"],
                limit_force_n=d["limit_force_n"],
                end_force_n=d.get("end_force_n"),
                contact=bool(d.get("contact", False)),
                plate_press_m=d.get("plate_press_m"),
            )
        except KeyError as e:
            raise PlanFormatError(f"phase {d.get('name', '?')!r} is missing the key {e.args[0]!r}") from None

    def equals(self, other: Phase) -> bool:
        """Exact equality of every field and sample."""
        return (
            self.name == other.name
            and self.contact == other.contact
            and self.limit_force_n == other.limit_force_n
            and self.end_force_n == other.end_force_n
            and self.plate_press_m == other.plate_press_m
            and all(
                np.array_equal(getattr(self, k), getattr(other, k))
                for k in ("t_s", "tip_pos_m", "tip_quat", "pitch_rad", "roll_rad")
            )
        )


@dataclass(frozen=True)
class PlanSample:
    """The plan evaluated at one time: tip pose, utensil targets and the active phase."""

    t_s: float
    phase_index: int
    tip_pos_m: np.ndarray  # (3,)
    tip_quat: np.ndarray  # (4,)
    pitch_rad: float
    roll_rad: float


@dataclass(frozen=True, eq=False)
class SkillPlan:
    """An ordered tuple of phases produced by one skill.

    Attributes:
        skill: the skill's registry name (e.g. "push_pos_x").
        phases: the phases in execution order; times increase strictly across them.
        params: the skill's parameters as plain JSON values (for reports and replays).
        plate: the plate the plan was made for (its pose places the plate frame in the base).
        food: the food item's dict, or None.
    """

    skill: str
    phases: tuple[Phase, ...]
    params: dict = field(default_factory=dict)
    plate: Plate = field(default_factory=Plate)
    food: dict | None = None

    def __post_init__(self) -> None:
        phases = tuple(self.phases)
        if not phases:
            raise PlanFormatError(f"plan {self.skill!r} has no phases")
        for k in range(1, len(phases)):
            a, b = phases[k - 1], phases[k]
            if not b.t_s[0] > a.t_s[-1]:
                raise PlanFormatError(
                    f"plan {self.skill!r}: phase {k} ({b.name!r}) starts at {b.t_s[0]!r} s, "
                    f"not after phase {k - 1} ({a.name!r}) ends at {a.t_s[-1]!r} s"
                )
        object.__setattr__(self, "phases", phases)

    # -- whole-plan views -------------------------------------------------------------
    @property
    def n(self) -> int:
        """Total number of samples (waypoints)."""
        return sum(p.n for p in self.phases)

    @property
    def duration_s(self) -> float:
        return float(self.phases[-1].t_s[-1] - self.phases[0].t_s[0])

    def stacked(self) -> dict[str, np.ndarray]:
        """All samples concatenated: t_s (N,), tip_pos_m (N,3), tip_quat (N,4), pitch_rad (N,),
        roll_rad (N,), phase_index (N,) int, contact (N,) bool. Arrays are read-only and the
        result is computed once per plan (simulators sample plans every substep)."""
        cached = self.__dict__.get("_stacked")
        if cached is not None:
            return dict(cached)
        out = {
            "t_s": np.concatenate([p.t_s for p in self.phases]),
            "tip_pos_m": np.concatenate([p.tip_pos_m for p in self.phases]),
            "tip_quat": np.concatenate([p.tip_quat for p in self.phases]),
            "pitch_rad": np.concatenate([p.pitch_rad for p in self.phases]),
            "roll_rad": np.concatenate([p.roll_rad for p in self.phases]),
            "phase_index": np.concatenate([np.full(p.n, i) for i, p in enumerate(self.phases)]),
            "contact": np.concatenate([np.full(p.n, p.contact) for p in self.phases]),
        }
        for a in out.values():
            a.setflags(write=False)
        object.__setattr__(self, "_stacked", out)
        return dict(out)

    def phase_index_at(self, t_s: float) -> int:
        """Index of the phase active at time t_s (the last phase past the end)."""
        for i, p in enumerate(self.phases):
            if t_s <= p.t_s[-1]:
                return i
        return len(self.phases) - 1

    def sample(self, t_s: float) -> PlanSample:
        """Linear interpolation (slerp for orientation) of the plan at time t_s, clamped."""
        s = self.stacked()
        t = s["t_s"]
        if t_s <= t[0]:
            i, f = 0, 0.0
        elif t_s >= t[-1]:
            i, f = len(t) - 2 if len(t) > 1 else 0, 1.0 if len(t) > 1 else 0.0
        else:
            i = int(np.searchsorted(t, t_s, side="right") - 1)
            f = float((t_s - t[i]) / (t[i + 1] - t[i]))
        j = min(i + 1, len(t) - 1)
        pos = (1 - f) * s["tip_pos_m"][i] + f * s["tip_pos_m"][j]
        q = slerp(s["tip_quat"][i], s["tip_quat"][j], np.array([f]))[0]
        pitch = (1 - f) * s["pitch_rad"][i] + f * s["pitch_rad"][j]
        roll = (1 - f) * s["roll_rad"][i] + f * s["roll_rad"][j]
        return PlanSample(float(t_s), self.phase_index_at(t_s), pos, q, float(pitch), float(roll))

    def shifted(self, dt_s: float) -> SkillPlan:
        """The same plan with every time shifted by dt_s (to chain plans)."""
        phases = tuple(
            dataclasses.replace(p, t_s=p.t_s + dt_s)
            for p in self.phases
        )
        return SkillPlan(self.skill, phases, dict(self.params), self.plate, self.food)

    # -- JSON -------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "schema_version": PLAN_SCHEMA_VERSION,
            "type": "SkillPlan",
            "skill": self.skill,
            "params": self.params,
            "plate": self.plate.to_dict(),
            "food": self.food,
            "phases": [p.to_dict() for p in self.phases],
        }

    def to_json(self, indent: int | None = None) -> str:
        """JSON text; floats are written with ``repr`` so the round trip is exact."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict) -> SkillPlan:
        if not isinstance(d, dict) or d.get("type") != "SkillPlan":
            raise PlanFormatError("not a SkillPlan: the JSON object needs \"type\": \"SkillPlan\"")
        v = d.get("schema_version")
        if v != PLAN_SCHEMA_VERSION:
            raise PlanFormatError(f"SkillPlan schema_version {v!r} is not supported (this library reads {PLAN_SCHEMA_VERSION})")
        try:
            phases = tuple(Phase.from_dict(p) for p in d["phases"])
            return cls(
                skill=str(d["skill"]),
                phases=phases,
                params=dict(d.get("params") or {}),
                plate=Plate.from_dict(d["plate"]) if d.get("plate") else Plate(),
                food=d.get("food"),
            )
        except KeyError as e:
            raise PlanFormatError(f"SkillPlan is missing the key {e.args[0]!r}") from None

    @classmethod
    def from_json(cls, text: str) -> SkillPlan:
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise PlanFormatError(f"SkillPlan JSON is malformed: {e}") from None
        return cls.from_dict(d)

    def equals(self, other: SkillPlan) -> bool:
        """Exact equality (every sample bit for bit)."""
        return (
            self.skill == other.skill
            and self.params == other.params
            and self.plate == other.plate
            and self.food == other.food
            and len(self.phases) == len(other.phases)
            and all(a.equals(b) for a, b in zip(self.phases, other.phases, strict=True))
        )


def concatenate(plans: Sequence[SkillPlan], gap_s: float = 0.5) -> list[SkillPlan]:
    """Shift plans so that each starts ``gap_s`` after the previous one ends."""
    out: list[SkillPlan] = []
    t_end = None
    for p in plans:
        if t_end is not None:
            p = p.shifted(t_end + gap_s - p.phases[0].t_s[0])
        out.append(p)
        t_end = p.phases[-1].t_s[-1]
    return out
