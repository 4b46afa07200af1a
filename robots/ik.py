"""Inverse kinematics of the utensil tip with mink.

Tasks: a frame task on the ``fork_tip`` site (position and orientation) and a low-cost posture
task toward the config's home (it picks one arm posture out of a 7-DoF null space and keeps
successive waypoints consistent). Limits: joint positions, joint velocities (per iteration,
over the time between waypoints) and collision avoidance between the arm/utensil housing and the
table and plate. The utensil joints are held at the plan's pitch/roll targets by an equality
constraint (mink's DoF-freezing task), so the arm alone places the tip.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from .robot import Robot
from .transforms import Transform

#: QP solver used by mink (daqp: a dual active-set solver, fast for these small QPs).
SOLVER = "daqp"
#: Clearance the IK keeps between the housing and the table/plate, and between the utensil and
#: the upper arm, m. Well above what the validator demands (``robots.validate.REQUIRED_CLEARANCE_M``)
#: so that the spline between waypoints and a release's rounding cannot flip a verdict.
IK_MIN_CLEARANCE_M = 0.005
#: Pairs closer than this enter the collision-avoidance QP constraint, m.
IK_COLLISION_DETECTION_M = 0.03


@dataclass(frozen=True)
class IKResult:
    """Outcome of one IK solve.

    Attributes:
        q: joint vector over ``robot.joints`` (n,), rad.
        pos_err_m: remaining tip position error, m.
        rot_err_rad: remaining tip orientation error, rad.
        iterations: QP iterations used.
        converged: both errors below the tolerances.
    """

    q: np.ndarray
    pos_err_m: float
    rot_err_rad: float
    iterations: int
    converged: bool


class TipIK:
    """Differential IK for the fork tip, warm-started along a path.

    Args:
        robot: the embodiment.
        collision: add mink's collision-avoidance limit (arm + utensil housing vs table and plate).
        pos_tol_m, rot_tol_rad: convergence tolerances.
    """

    def __init__(self, robot: Robot, collision: bool = True, pos_tol_m: float = 1e-4, rot_tol_rad: float = 1e-3):
        self.robot = robot
        m = robot.model
        self.configuration = mink.Configuration(m)
        self.tip_task = mink.FrameTask("fork_tip", "site", position_cost=1.0, orientation_cost=0.3, lm_damping=1e-6)
        self.posture_task = mink.PostureTask(m, cost=robot.config.ik_posture_cost)
        self.posture_task.set_target(robot.qpos(robot.home))
        ut_dofs = [int(robot.dof_idx[i]) for i in range(robot.n_arm, len(robot.joints))]
        self.freeze = mink.DofFreezingTask(m, dof_indices=ut_dofs)
        velocities = {j: float(v) for j, v in zip(robot.joints, robot.limits.velocity, strict=True)}
        self.limits: list = [mink.ConfigurationLimit(m), mink.VelocityLimit(m, velocities)]
        if collision:
            # Geom ids, not names: models converted from URDF leave their link geoms
            # unnamed, and a name-only list would silently drop the whole arm from the limit.
            housing = sorted(robot.geoms_arm | (robot.geoms_utensil - robot.geoms_tines))
            env = sorted(robot.geoms_table | robot.geoms_plate)
            pairs = [(housing, env)] if housing and env else []
            # Self collision that matters when feeding: the utensil swinging into the upper arm.
            # Links near the flange are excluded (they carry the utensil and cannot reach it).
            near = self._bodies_near_flange(3)
            upper = sorted(g for g in robot.geoms_arm if m.geom_bodyid[g] not in near)
            utensil = sorted(robot.geoms_utensil)
            if upper and utensil:
                pairs.append((utensil, upper))
            if pairs:
                self.limits.append(mink.CollisionAvoidanceLimit(
                    m, pairs, minimum_distance_from_collisions=IK_MIN_CLEARANCE_M, collision_detection_distance=IK_COLLISION_DETECTION_M))
        self.pos_tol_m, self.rot_tol_rad = pos_tol_m, rot_tol_rad
        self._data = mujoco.MjData(m)
        self._tines = np.array(sorted(robot.geoms_tines))
        self._plate = np.array(sorted(robot.geoms_plate))

    def _bodies_near_flange(self, depth: int) -> set[int]:
        """The flange body and its ``depth`` nearest ancestors and all their descendants."""
        m = self.robot.model
        b = m.site_bodyid[self.robot.site_flange]
        for _ in range(depth):
            if m.body_parentid[b] > 0:
                b = m.body_parentid[b]
        out = set()
        for i in range(m.nbody):
            j = i
            while j > 0:
                if j == b:
                    out.add(i)
                    break
                j = m.body_parentid[j]
        return out

    def collides(self, q: np.ndarray) -> bool:
        """Whether joints q (n,) put any geom pair in penetration, tine-plate contact excepted."""
        d = self._data
        d.qpos[:] = self.robot.qpos(q)
        mujoco.mj_kinematics(self.robot.model, d)
        mujoco.mj_collision(self.robot.model, d)
        if d.ncon == 0:
            return False
        g = d.contact.geom[: d.ncon]
        pen = d.contact.dist[: d.ncon] < 0
        tp = (np.isin(g[:, 0], self._tines) & np.isin(g[:, 1], self._plate)) | (
            np.isin(g[:, 1], self._tines) & np.isin(g[:, 0], self._plate))
        return bool(np.any(pen & ~tp))

    def solve(self, target: Transform, pitch_rad: float, roll_rad: float, q0: np.ndarray,
              dt_s: float = 0.1, max_iters: int = 30, posture: np.ndarray | None = None) -> IKResult:
        """Joint angles placing ``fork_tip`` at ``target`` (base frame) with the utensil at
        (pitch, roll), starting from ``q0`` (n,).

        ``dt_s`` is the time available to move from q0 (the velocity limit bounds each step by
        v_max * dt_s). ``posture`` (n,) is the posture the first steps lean toward; default q0,
        which keeps successive waypoints of a path from wandering in the null space.
        """
        self.posture_task.set_target(self.robot.qpos(q0 if posture is None else posture))
        r = self.robot
        q = r.qpos(q0)
        q[r.qpos_idx[r.n_arm]] = pitch_rad
        q[r.qpos_idx[r.n_arm + 1]] = roll_rad
        cfg = self.configuration
        cfg.update(q)
        self.tip_task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target.R), target.p))
        pos_err = rot_err = np.inf
        it = 0
        # The posture task only regularizes the first steps: kept on, it would pull the tip off
        # its target on a 6-DoF arm, which has no null space to satisfy it in.
        with_posture = [self.tip_task, self.posture_task]
        tip_only = [self.tip_task]
        for it in range(1, max_iters + 1):
            tasks = with_posture if it <= 2 else tip_only
            try:
                v = mink.solve_ik(cfg, tasks, dt_s, SOLVER, damping=1e-9,
                                  limits=self.limits, constraints=[self.freeze])
            except mink.NoSolutionFound:
                # Infeasible QP (the start already violates a collision bound): step without the
                # collision limit; the validator's own collision check still sees the result.
                try:
                    v = mink.solve_ik(cfg, tasks, dt_s, SOLVER, damping=1e-9,
                                      limits=self.limits[:2], constraints=[self.freeze])
                except mink.NoSolutionFound:
                    break
            cfg.integrate_inplace(v, dt_s)
            err = self.tip_task.compute_error(cfg)
            pos_err, rot_err = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
            if pos_err < self.pos_tol_m and rot_err < self.rot_tol_rad:
                break
        qn = cfg.q[r.qpos_idx].copy()
        return IKResult(qn, pos_err, rot_err, it, pos_err < self.pos_tol_m and rot_err < self.rot_tol_rad)

    def _wrapped(self, res: IKResult) -> IKResult:
        """A start posture with each joint whose range spans a whole turn or more (a continuous
        joint given +-2 pi, as a Kinova's) turned by whole turns to the angle within its range
        nearest home: the same pose, the angle a controller reports. Mink's QP sees such a
        joint as unlimited and may land a turn beyond it."""
        r = self.robot
        lo, hi, home = r.limits.position_min, r.limits.position_max, r.home
        q = res.q.copy()
        turn = 2 * np.pi
        for j in range(r.n_arm):
            if hi[j] - lo[j] < turn - 1e-9 or lo[j] <= q[j] <= hi[j]:
                continue
            k = np.round((home[j] - q[j]) / turn)
            cands = q[j] + turn * (k + np.arange(-2, 3))
            inside = cands[(cands >= lo[j]) & (cands <= hi[j])]
            if inside.size:
                q[j] = inside[np.argmin(np.abs(inside - home[j]))]
        return dataclasses.replace(res, q=q)

    def solve_global(self, target: Transform, pitch_rad: float, roll_rad: float, seeds: int = 12,
                     seed: int = 0) -> IKResult:
        """IK from the home posture, and if that lands in a local minimum, from seeded random
        postures within the limits; returns the converged solution closest to home (or the
        best residual if none converged). Deterministic for a given ``seed``."""
        r = self.robot
        home = r.home
        best = self._wrapped(self.solve(target, pitch_rad, roll_rad, home, dt_s=2.0, max_iters=200, posture=home))
        if best.converged and not self.collides(best.q):
            return best
        rng = np.random.default_rng(seed)
        lo = np.maximum(r.limits.position_min, -np.pi)
        hi = np.minimum(r.limits.position_max, np.pi)
        found: list[IKResult] = []
        for _ in range(seeds):
            q0 = home.copy()
            q0[: r.n_arm] = rng.uniform(lo[: r.n_arm], hi[: r.n_arm])
            res = self._wrapped(self.solve(target, pitch_rad, roll_rad, q0, dt_s=2.0, max_iters=150, posture=q0))
            if res.converged and not self.collides(res.q):
                found.append(res)
                if len(found) >= 3:
                    break
            elif res.pos_err_m + res.rot_err_rad < best.pos_err_m + best.rot_err_rad:
                best = res
        if found:
            return min(found, key=lambda x: float(np.linalg.norm(x.q[: r.n_arm] - home[: r.n_arm])))
        return best
