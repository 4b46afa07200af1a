"""Kinematic validation of a SkillPlan on one embodiment.

Pipeline: plate-frame tip poses -> base frame -> IK per waypoint (mink, warm-started along the
path) -> time parameterization (ruckig) -> dense sampling of the joint trajectory in MuJoCo:
forward kinematics, collisions and clearances, tip-path deviation, limits.

An infeasible plan is a :class:`ValidationReport` with reasons, never an exception; only a
malformed trajectory raises (``ValueError`` naming the index).
"""
from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import asdict, dataclass, field

import mujoco
import numpy as np

from skills import Plate, SkillPlan
from skills.geometry import matrix_from_quat

from .errors import TrajectoryError
from .ik import TipIK
from .robot import Robot
from .timing import JointTrajectory, parameterize
from .transforms import Transform

#: Feasibility thresholds (documented in the README).
IK_POS_TOL_M = 1e-3
IK_ROT_TOL_RAD = 0.02
TIP_DEVIATION_TOL_M = 2e-3
CLEARANCE_MARGIN_M = 0.02
#: What validation demands of every non-intended contact pair (arm and utensil housing vs table
#: and plate, utensil vs arm): no penetration. The IK keeps ``robots.ik.IK_MIN_CLEARANCE_M`` so
#: that an accepted plan clears this with room to spare.
REQUIRED_CLEARANCE_M = 0.0
#: How much deeper than its phase's ``plate_press_m`` (0 when the phase declares none) a tine may
#: touch into the plate in a contact phase, m: the skills' fork model and the utensil's collision
#: primitives differ by about this much. Outside contact phases tines must not touch the plate.
PRESS_TOLERANCE_M = 0.002
SAMPLE_DT_S = 0.01
_TABLE, _PLATE, _TINES, _BODY = 0, 1, 2, 3


@dataclass(frozen=True)
class Violation:
    """One broken rule: what, where (waypoint index or time), which joint/geoms, by how much."""

    kind: str
    message: str
    waypoint: int | None = None
    t_s: float | None = None
    joint: str | None = None
    value: float | None = None
    limit: float | None = None

    @property
    def excess(self) -> float | None:
        if self.value is None or self.limit is None:
            return None
        return abs(self.value) - abs(self.limit)


@dataclass(frozen=True)
class ValidationReport:
    """What validation found (JSON-serializable with :meth:`to_dict`).

    Attributes:
        robot, skill: names.
        feasible: no violation.
        reasons: one human sentence per violation kind (the first occurrence, with counts).
        violations: every violation found (capped per kind).
        ik_pos_err_m, ik_rot_err_rad: (N,) per-waypoint IK residuals.
        ik_iterations: (N,) QP iterations per waypoint.
        tip_deviation_m: worst distance of the sampled tip from the planned path during contact
            phases, m (0 when the plan has none).
        tip_deviation_per_phase_m: phase name -> worst deviation (contact phases only).
        min_clearance_m: "table", "plate", "self" -> smallest distance seen, m (capped at the
            check margin, 0.02 m: "at least this much"); negative = penetration.
        clearance_margin_m: smallest clearance over "table", "plate" and "self" minus
            ``REQUIRED_CLEARANCE_M``, m: how far the plan is from flipping on clearance (negative
            when infeasible for it).
        joint_limit_margin: joint -> smallest distance to a position limit, rad (inf if unlimited).
        peak_qd, peak_qdd, peak_qddd: joint -> peak |value| over the sampled trajectory.
        limit_qd, limit_qdd, limit_qddd: joint -> the limit.
        duration_s: duration of the time-parameterized trajectory, s.
        planned_duration_s: duration the plan asked for, s.
        stretched_segments: segments ruckig had to slow down to respect the limits.
        timings_s: stage -> wall time, s.
    """

    robot: str
    skill: str
    feasible: bool
    reasons: tuple[str, ...]
    violations: tuple[Violation, ...]
    n_waypoints: int
    ik_pos_err_m: np.ndarray
    ik_rot_err_rad: np.ndarray
    ik_iterations: np.ndarray
    tip_deviation_m: float
    tip_deviation_per_phase_m: dict
    min_clearance_m: dict
    clearance_margin_m: float
    joint_limit_margin: dict
    peak_qd: dict
    peak_qdd: dict
    peak_qddd: dict
    limit_qd: dict
    limit_qdd: dict
    limit_qddd: dict
    duration_s: float
    planned_duration_s: float
    stretched_segments: int
    timings_s: dict
    trajectory: JointTrajectory | None = field(default=None, repr=False)

    def to_dict(self, include_trajectory: bool = False) -> dict:
        def clean(x):
            if isinstance(x, np.ndarray):
                return [clean(v) for v in x.tolist()]
            if isinstance(x, dict):
                return {k: clean(v) for k, v in x.items()}
            if isinstance(x, (list, tuple)):
                return [clean(v) for v in x]
            if isinstance(x, (float, np.floating)):
                x = float(x)
                return x if math.isfinite(x) else ("inf" if x > 0 else "-inf")
            if isinstance(x, (np.integer,)):
                return int(x)
            if isinstance(x, (np.bool_,)):
                return bool(x)
            return x

        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k not in ("trajectory", "violations")}
        d["violations"] = [dict(asdict(v), excess=v.excess) for v in self.violations]
        d = clean(d)
        d["schema_version"] = 1
        if include_trajectory and self.trajectory is not None:
            d["trajectory"] = {"t_knots": self.trajectory.t_knots.tolist(), "q_knots": self.trajectory.q_knots.tolist()}
        return d

    def to_json(self, indent: int | None = 2) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    def summary(self) -> str:
        """A few human lines."""
        head = f"{self.robot} / {self.skill}: {'FEASIBLE' if self.feasible else 'INFEASIBLE'}"
        lines = [head,
                 f"  waypoints {self.n_waypoints}, duration {self.duration_s:.2f} s (planned {self.planned_duration_s:.2f} s)",
                 f"  IK residual max {1e3 * float(np.max(self.ik_pos_err_m, initial=0)):.3f} mm / "
                 f"{math.degrees(float(np.max(self.ik_rot_err_rad, initial=0))):.3f} deg",
                 f"  tip-path deviation in contact {1e3 * self.tip_deviation_m:.3f} mm",
                 "  min clearance " + ", ".join(f"{k} {clearance_text(v)}" for k, v in self.min_clearance_m.items())
                 + f" (margin {clearance_text(self.clearance_margin_m + REQUIRED_CLEARANCE_M, REQUIRED_CLEARANCE_M)}"
                 f" over the {1e3 * REQUIRED_CLEARANCE_M:.0f} mm required)"]
        lines += [f"  - {r}" for r in self.reasons]
        return "\n".join(lines)


def clearance_text(clearance_m: float, minus_m: float = 0.0) -> str:
    """A clearance (less ``minus_m``) in mm; one at the check's cap (CLEARANCE_MARGIN_M) is a
    bound, not a measurement: ">= 20.0 mm"."""
    mm = 1e3 * (clearance_m - minus_m)
    return f">= {mm:.1f} mm" if clearance_m >= CLEARANCE_MARGIN_M - 1e-9 else f"{mm:.1f} mm"


def _check_model(robot: Robot) -> mujoco.MjModel:
    """A copy of the model whose geoms report contacts within the clearance margin."""
    m = copy.copy(robot.model)
    m.geom_margin[:] = CLEARANCE_MARGIN_M
    return m


class Validator:
    """Reusable validation machinery for one robot (IK solver, check model, scratch data)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.ik = TipIK(robot)
        self.check_model = _check_model(robot)
        self.data = mujoco.MjData(self.check_model)
        m = self.check_model
        self._cat = {}
        for g in range(m.ngeom):
            if g in robot.geoms_table:
                self._cat[g] = "table"
            elif g in robot.geoms_plate:
                self._cat[g] = "plate"
            elif g in robot.geoms_tines:
                self._cat[g] = "tines"
            else:
                self._cat[g] = "body"
        codes = {"table": _TABLE, "plate": _PLATE, "tines": _TINES, "body": _BODY}
        self._cat_id = np.array([codes[self._cat[g]] for g in range(m.ngeom)])
        self._names = [m.geom(g).name or m.body(m.geom_bodyid[g]).name for g in range(m.ngeom)]

    def _classify_contacts(self, K, G, D, ts, seg_phase, phases, clearance, violations) -> None:
        """Sort sampled contacts into intended tine-plate contact, clearances and collisions."""
        c1, c2 = self._cat_id[G[:, 0]], self._cat_id[G[:, 1]]
        contact_phase = np.array([phases[i].contact for i in seg_phase[K]], dtype=bool)
        intended = ((c1 == _TINES) & (c2 == _PLATE)) | ((c1 == _PLATE) & (c2 == _TINES))
        allowed = np.array([(phases[i].plate_press_m or 0.0) + PRESS_TOLERANCE_M for i in seg_phase[K]])
        bad_tines = intended & (D < 0) & (~contact_phase | (-D > allowed))
        seen: set = set()
        bt = np.nonzero(bad_tines)[0]
        for j in bt[np.argsort(D[bt], kind="stable")]:  # each phase reported by its deepest touch
            key = ("tines-plate", int(seg_phase[K[j]]))
            if key in seen:
                continue
            seen.add(key)
            g1, g2, dist, t = int(G[j, 0]), int(G[j, 1]), float(D[j]), float(ts[K[j]])
            why = ("outside a contact phase" if not contact_phase[j]
                   else f"{-1e3 * dist:.1f} mm deep (allowed: the phase's press {1e3 * (phases[int(seg_phase[K[j]])].plate_press_m or 0.0):.1f} mm "
                        f"+ {1e3 * PRESS_TOLERANCE_M:.0f} mm)")
            violations.append(Violation("collision", f"t={t:.2f} s: tines touch the plate "
                                        f"({self._names[g1]} / {self._names[g2]}) {why}", t_s=t, value=dist, limit=0.0))
        other = ~intended
        is_table = (c1 == _TABLE) | (c2 == _TABLE)
        is_plate = ~is_table & ((c1 == _PLATE) | (c2 == _PLATE))
        for cat, sel in (("table", other & is_table), ("plate", other & is_plate), ("self", other & ~is_table & ~is_plate)):
            if np.any(sel):
                clearance[cat] = min(clearance[cat], float(np.min(D[sel])))
        bad = np.nonzero(other & (D < REQUIRED_CLEARANCE_M))[0]
        # Deepest first, so that each pair is reported by its worst penetration.
        for j in bad[np.argsort(D[bad], kind="stable")]:
            g1, g2, dist, t = int(G[j, 0]), int(G[j, 1]), float(D[j]), float(ts[K[j]])
            key = (self._names[g1], self._names[g2])
            if key in seen:
                continue
            seen.add(key)
            violations.append(Violation(
                "collision", f"t={t:.2f} s (phase {phases[seg_phase[K[j]]].name!r}): {self._names[g1]} collides "
                             f"with {self._names[g2]} by {-1e3 * dist:.1f} mm", t_s=t, value=dist, limit=0.0))

    def validate(self, plan: SkillPlan, plate: Plate | None = None, q_start: np.ndarray | None = None) -> ValidationReport:
        """Validate ``plan`` in four named stages: :meth:`_solve_path` (IK at every waypoint),
        :meth:`_time_parameterize` (ruckig), :meth:`_check_geometry` (dense collision,
        clearance and tip-path checks) and :meth:`_check_limits` (joint positions, velocity,
        acceleration, jerk)."""
        r = self.robot
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        plate = plate if plate is not None else r.plate
        s = plan.stacked()
        pos_b = plate.to_base(s["tip_pos_m"])
        violations: list[Violation] = []

        ik = self._solve_path(plan, s, plate.rotation(), pos_b, q_start, violations)
        timings["ik"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        traj = self._time_parameterize(ik.q, s["t_s"], plan, violations)
        timings["timing"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        geo = self._check_geometry(traj, plan, s["phase_index"], pos_b, violations)
        lim = self._check_limits(traj, violations)
        timings["check"] = time.perf_counter() - t2
        timings["total"] = time.perf_counter() - t0

        names, limits = r.joints, r.limits
        return ValidationReport(
            robot=r.name, skill=plan.skill, feasible=not violations, reasons=_reasons(violations),
            violations=tuple(violations), n_waypoints=len(s["t_s"]), ik_pos_err_m=ik.pos_err_m,
            ik_rot_err_rad=ik.rot_err_rad, ik_iterations=ik.iterations,
            tip_deviation_m=max(geo.deviation_per_phase_m.values(), default=0.0),
            tip_deviation_per_phase_m=geo.deviation_per_phase_m, min_clearance_m=geo.clearance_m,
            clearance_margin_m=min(geo.clearance_m.values()) - REQUIRED_CLEARANCE_M,
            joint_limit_margin=lim.position_margin, peak_qd=lim.peaks["qd"], peak_qdd=lim.peaks["qdd"],
            peak_qddd=lim.peaks["qddd"], limit_qd=dict(zip(names, map(float, limits.velocity), strict=True)),
            limit_qdd=dict(zip(names, map(float, limits.acceleration), strict=True)),
            limit_qddd=dict(zip(names, map(float, limits.jerk), strict=True)), duration_s=traj.duration_s,
            planned_duration_s=plan.duration_s, stretched_segments=int(np.sum(traj.stretched)), timings_s=timings,
            trajectory=traj,
        )

    def _solve_path(self, plan: SkillPlan, s: dict, Rp: np.ndarray, pos_b: np.ndarray,
                    q_start: np.ndarray | None, violations: list[Violation]) -> _PathIK:
        """IK at every waypoint, warm-started along the path (the first one globally, from
        seeded postures, unless ``q_start`` is given); unreachable waypoints become violations."""
        r = self.robot
        N = len(s["t_s"])
        Q = np.zeros((N, len(r.joints)))
        pe, re_, its = np.zeros(N), np.zeros(N), np.zeros(N, dtype=int)
        q = r.home.copy() if q_start is None else np.asarray(q_start, dtype=float)
        for i in range(N):
            target = Transform(Rp @ matrix_from_quat(s["tip_quat"][i]), pos_b[i])
            dt = 2.0 if i == 0 else max(float(s["t_s"][i] - s["t_s"][i - 1]), 1e-3)
            if i == 0 and q_start is None:
                res = self.ik.solve_global(target, float(s["pitch_rad"][i]), float(s["roll_rad"][i]))
            else:
                res = self.ik.solve(target, float(s["pitch_rad"][i]), float(s["roll_rad"][i]), q, dt_s=dt,
                                    max_iters=200 if i == 0 else 30)
            Q[i], pe[i], re_[i], its[i] = res.q, res.pos_err_m, res.rot_err_rad, res.iterations
            q = res.q
        phase_of, phases = s["phase_index"], plan.phases
        for i in np.nonzero((pe > IK_POS_TOL_M) | (re_ > IK_ROT_TOL_RAD))[0][:20]:
            violations.append(Violation(
                "ik", f"waypoint {i} (phase {phases[phase_of[i]].name!r}) unreachable: tip residual "
                      f"{1e3 * pe[i]:.2f} mm / {math.degrees(re_[i]):.2f} deg (allowed {1e3 * IK_POS_TOL_M:.1f} mm / "
                      f"{math.degrees(IK_ROT_TOL_RAD):.1f} deg)", waypoint=int(i), value=float(pe[i]), limit=IK_POS_TOL_M))
        return _PathIK(Q, pe, re_, its)

    def _time_parameterize(self, Q: np.ndarray, t_s: np.ndarray, plan: SkillPlan,
                           violations: list[Violation]) -> JointTrajectory:
        """The joint path timed within the limits, at rest at the end of each phase (stop
        conditions act there). A failure is reported, not raised: the first waypoint is held so
        that the remaining checks still run."""
        lim = self.robot.limits
        try:
            return parameterize(Q, t_s, lim, phase_ends=np.cumsum([p.n for p in plan.phases]) - 1)
        except TrajectoryError as e:
            violations.append(Violation("timing", f"time parameterization failed: {e}"))
            return parameterize(Q[:1].repeat(2, axis=0), np.array([0.0, 1.0]), lim)

    def _check_geometry(self, traj: JointTrajectory, plan: SkillPlan, phase_of: np.ndarray, pos_b: np.ndarray,
                        violations: list[Violation]) -> _Geometry:
        """Every ``SAMPLE_DT_S``: contacts (collisions and clearances) and the tip's distance from
        its planned path in contact phases."""
        r, m, d = self.robot, self.check_model, self.data
        phases = plan.phases
        N = len(pos_b)
        stride = max(1, int(round(SAMPLE_DT_S / traj.dt_s)))
        sel_idx = np.unique(np.append(np.arange(0, len(traj.t), stride), len(traj.t) - 1))
        ts = traj.t[sel_idx]
        qs, seg = traj.q[sel_idx], traj.segment_of(ts)
        tips = np.zeros((len(ts), 3))
        clearance = {"table": CLEARANCE_MARGIN_M, "plate": CLEARANCE_MARGIN_M, "self": CLEARANCE_MARGIN_M}
        seg_phase = phase_of[np.minimum(seg + 1, N - 1)]
        ks, gs, ds = [], [], []
        qpos_idx, site_tip = r.qpos_idx, r.site_tip
        for k in range(len(ts)):
            d.qpos[qpos_idx] = qs[k]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            tips[k] = d.site_xpos[site_tip]
            if d.ncon:
                ks.append(np.full(d.ncon, k))
                gs.append(d.contact.geom[: d.ncon].copy())
                ds.append(d.contact.dist[: d.ncon].copy())
        if ks:
            K, G, D = np.concatenate(ks), np.concatenate(gs), np.concatenate(ds)
            self._classify_contacts(K, G, D, ts, seg_phase, phases, clearance, violations)

        # Tip-path deviation during contact phases (base frame, planned polyline of each phase).
        dev_phase: dict[str, float] = {}
        for pi_, ph in enumerate(phases):
            if not ph.contact:
                continue
            sel = seg_phase == pi_
            idx = np.nonzero(phase_of == pi_)[0]
            if not np.any(sel) or len(idx) == 0:
                continue
            # The path into the phase starts at the previous phase's last waypoint.
            path = pos_b[np.concatenate([[idx[0] - 1], idx])] if idx[0] > 0 else pos_b[idx]
            dev_phase[ph.name] = float(np.max(_dist_to_polyline(tips[sel], path)))
        for name, dv in dev_phase.items():
            if dv > TIP_DEVIATION_TOL_M:
                violations.append(Violation("tip_deviation", f"phase {name!r}: tip leaves its path by "
                                            f"{1e3 * dv:.2f} mm (allowed {1e3 * TIP_DEVIATION_TOL_M:.1f} mm)",
                                            value=dv, limit=TIP_DEVIATION_TOL_M))
        return _Geometry(clearance, dev_phase)

    def _check_limits(self, traj: JointTrajectory, violations: list[Violation]) -> _Limits:
        """Joint position limits and peak velocity, acceleration and jerk on every control sample."""
        names, lim = self.robot.joints, self.robot.limits
        q_all, t_all = traj.q, traj.t
        qddd = np.abs(np.diff(traj.qdd, axis=0)) / traj.dt_s if len(traj.t) > 1 else np.zeros_like(traj.qdd)
        margin = {}
        for j, name in enumerate(names):
            gap = np.minimum(q_all[:, j] - lim.position_min[j], lim.position_max[j] - q_all[:, j])
            mm = float(np.min(gap))
            margin[name] = mm
            if mm < 0:
                k = int(np.argmin(gap))
                violations.append(Violation("position_limit", f"joint {name} at t={t_all[k]:.2f} s is {-mm:.4f} rad beyond "
                                            f"its range [{lim.position_min[j]:.4f}, {lim.position_max[j]:.4f}]",
                                            t_s=float(t_all[k]), joint=name, value=float(q_all[k, j]),
                                            limit=float(lim.position_max[j] if q_all[k, j] > 0 else lim.position_min[j])))
        peaks = {}
        for key, arr, lims, unit in (("qd", traj.qd, lim.velocity, "rad/s"), ("qdd", traj.qdd, lim.acceleration, "rad/s^2"),
                                     ("qddd", qddd, lim.jerk, "rad/s^3")):
            pk = np.max(np.abs(arr), axis=0) if len(arr) else np.zeros(len(names))
            peaks[key] = {n_: float(v) for n_, v in zip(names, pk, strict=True)}
            for j, n_ in enumerate(names):
                if pk[j] > lims[j] * (1 + 1e-6) + 1e-9:
                    k = min(int(np.argmax(np.abs(arr[:, j]))), len(t_all) - 1)
                    violations.append(Violation(f"{key}_limit", f"joint {n_} {key} {pk[j]:.3f} {unit} exceeds "
                                                f"{lims[j]:.3f} {unit} by {pk[j] - lims[j]:.3f} at t={t_all[k]:.2f} s",
                                                t_s=float(t_all[k]), joint=n_, value=float(pk[j]),
                                                limit=float(lims[j])))
        return _Limits(margin, peaks)


@dataclass(frozen=True)
class _PathIK:
    """IK along the path: joints (N, n), residuals (N,) m and rad, QP iterations (N,)."""

    q: np.ndarray
    pos_err_m: np.ndarray
    rot_err_rad: np.ndarray
    iterations: np.ndarray


@dataclass(frozen=True)
class _Geometry:
    """Smallest clearance per category, m, and worst tip deviation per contact phase, m."""

    clearance_m: dict[str, float]
    deviation_per_phase_m: dict[str, float]


@dataclass(frozen=True)
class _Limits:
    """Distance to the position limits per joint, rad, and peak |qd|, |qdd|, |qddd| per joint."""

    position_margin: dict[str, float]
    peaks: dict[str, dict[str, float]]


def _reasons(violations: list[Violation]) -> tuple[str, ...]:
    """One sentence per violation kind: its first occurrence, with how many more there are."""
    out = []
    for kind in dict.fromkeys(v.kind for v in violations):
        vs = [v for v in violations if v.kind == kind]
        out.append(vs[0].message + (f" (+{len(vs) - 1} more {kind} violations)" if len(vs) > 1 else ""))
    return tuple(out)


def _dist_to_polyline(pts: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance of each point (K, 3) to the polyline through path (M, 3)."""
    if len(path) == 1:
        return np.linalg.norm(pts - path[0], axis=1)
    a, b = path[:-1], path[1:]
    ab = b - a
    L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
    ap = pts[:, None, :] - a[None]
    u = np.clip(np.sum(ap * ab[None], axis=2) / L2[None], 0.0, 1.0)
    closest = a[None] + u[..., None] * ab[None]
    return np.min(np.linalg.norm(pts[:, None, :] - closest, axis=2), axis=1)


_validators: dict[int, Validator] = {}


def validate(robot: Robot, plan: SkillPlan, plate: Plate | None = None, q_start: np.ndarray | None = None) -> ValidationReport:
    """Validate a plan on a robot (see the module docstring).

    Args:
        robot: from :func:`robots.load`.
        plan: the SkillPlan (tip poses in the plate frame).
        plate: where the plate frame sits in the base frame; default: the robot config's plate.
        q_start: joint vector (n,) to warm-start the first IK from; default: the config's home.
    Returns:
        A :class:`ValidationReport`; ``report.feasible`` says whether the plan can run.
    """
    v = _validators.get(id(robot))
    if v is None or v.robot is not robot:
        v = _validators[id(robot)] = Validator(robot)
    return v.validate(plan, plate, q_start)
