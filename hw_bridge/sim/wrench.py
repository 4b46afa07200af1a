"""Wrench sources for the simulated F/T sensor: what the sensor feels, in its own frame.

* :class:`MujocoContactWrench` (default): MuJoCo finds the contacts of the utensil geoms with the
  environment on a copy of the robot's model with an added block (food held against the plate
  rim). The force is that of one compliant body indented by the fork: ``stiffness * depth`` with
  depth the deepest penetration, along the depth-weighted mean contact normal, applied at the
  depth-weighted mean contact point, moved into the ``ft_sensor`` site frame with its torque about
  the sensor origin. (A kinematically driven arm has no dynamics for MuJoCo's constraint forces
  to mean anything; they came out erratic. Summing a spring per contact would make the food
  stiffer wherever more tines touch it.)
* :class:`RecordedWrench`: a recorded series (t, Fx, Fy, Fz, Tx, Ty, Tz) — the hand-off format
  for the mpm engine's fork wrench (:func:`series_from_mpm` converts ``scene.wrench()``) — played
  back from the first call, or, given the simulated tip's path, by where the streamed tip is
  (:func:`nearest_on_path`): the bridge's trajectory is time-scaled against the SkillPlan and
  starts after arming and tare, so the same force at the same *place* needs the position.
  :func:`save_wrench_record` / :func:`load_wrench_record` keep a series (and path) in an ``.npz``
  (``repeat-feeding hil --wrench``).
"""
from __future__ import annotations

import io
from collections.abc import Callable

import mujoco
import numpy as np

from skills.files import write_atomic

from ..errors import ConfigError

_PLUS_X = np.array([1.0, 0.0])
_PLUS_X.flags.writeable = False  # a shared default argument


def push_direction(plan) -> np.ndarray:
    """(2,) unit push direction in the plate frame: the xy travel of the plan's first phase with
    an ``end_force_n`` (the push)."""
    for ph in plan.phases:
        if ph.end_force_n is not None:
            d = ph.tip_pos_m[-1, :2] - ph.tip_pos_m[0, :2]
            n = float(np.linalg.norm(d))
            if n > 1e-6:
                return d / n
    raise ConfigError(f"plan {plan.skill!r} has no phase with an end force that moves the tip sideways (no push)")


class MujocoContactWrench:
    """Args:
        robot: a ``robots.Robot``.
        q_full: callable -> (n,) current joints over ``robot.joints`` (arm then utensil), rad.
        wall_at_m: distance of the wall's near face from the plate centre along ``direction``, m;
            None adds no wall (contacts with plate and table only).
        direction: (2,) unit vector in the plate frame the wall faces (the push direction).
        wall_height_m: height of the wall above the plate surface, m.
        stiffness_n_m: stiffness of the food block, N/m (1000: the 3 N push end force at 3 mm).
    """

    def __init__(self, robot, q_full: Callable[[], np.ndarray], wall_at_m: float | None = None,
                 direction: np.ndarray = _PLUS_X, wall_height_m: float = 0.02,
                 stiffness_n_m: float = 1000.0):
        from robots.model import ENV_BITS, build_spec

        self.robot = robot
        self.q_full = q_full
        self.stiffness = stiffness_n_m
        spec = build_spec(robot.config)
        plate = robot.plate
        if wall_at_m is not None:
            d = np.asarray(direction, float) / np.linalg.norm(direction)
            thick = 0.01
            ctr_plate = np.array([d[0] * (wall_at_m + thick / 2), d[1] * (wall_at_m + thick / 2), wall_height_m / 2])
            ctr = plate.to_base(ctr_plate[None])[0]
            yaw = np.arctan2(d[1], d[0]) + plate.yaw_rad
            g = spec.worldbody.add_geom(name="hil_wall", type=mujoco.mjtGeom.mjGEOM_BOX,
                                        size=[thick / 2, 0.06, wall_height_m / 2], pos=ctr,
                                        quat=[np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)], rgba=[0.8, 0.3, 0.2, 1])
            g.contype, g.conaffinity = ENV_BITS
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        # Same names as the robot's model (the copy only adds the wall): map utensil geoms by name.
        names = {robot.model.geom(i).name for i in robot.geoms_utensil}
        self._utensil = {m.geom(n).id for n in names if n}
        self._qidx = np.array([m.jnt_qposadr[m.joint(j).id] for j in robot.joints])
        self._site = m.site("ft_sensor").id
        self.contacts: list[str] = []

    def __call__(self, now_s: float) -> np.ndarray:
        """(6,) [F (N), T (N m)] the environment exerts on the utensil, in the ft_sensor frame."""
        m, d = self.model, self.data
        d.qpos[:] = 0.0
        d.qpos[self._qidx] = self.q_full()
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        p_s = d.site_xpos[self._site]
        hit, depth, normal, point = [], 0.0, np.zeros(3), np.zeros(3)
        wsum = 0.0
        for i in range(d.ncon):
            c = d.contact[i]
            a, b = c.geom1 in self._utensil, c.geom2 in self._utensil
            if a == b or c.dist >= 0:
                continue
            w = -c.dist
            n = c.frame[:3] if b else -c.frame[:3]  # frame[:3] points from geom1 to geom2
            depth = max(depth, w)
            normal += w * n
            point += w * c.pos
            wsum += w
            hit.append(m.geom(c.geom1 if b else c.geom2).name)
        self.contacts = hit
        if wsum == 0.0:
            return np.zeros(6)
        f = self.stiffness * depth * normal / max(float(np.linalg.norm(normal)), 1e-12)
        tq = np.cross(point / wsum - p_s, f)
        R = d.site_xmat[self._site].reshape(3, 3)
        return np.concatenate([R.T @ f, R.T @ tq])


def nearest_on_path(path_m: np.ndarray, p_m: np.ndarray, start: int = 0) -> tuple[int, float, float]:
    """The point of a polyline nearest ``p_m``, searched forward from segment ``start``.

    Walks the segments ``[path[i], path[i + 1]]`` from ``start`` on while the next one is at
    least as near as the current one (the first local minimum of the distance), so a path that
    later doubles back near itself (a push, then a retreat from where it stopped) is not
    confused with its earlier part, and a point that has not reached the path yet stays at its
    start.

    Args:
        path_m: (K >= 2, 3) polyline, m.
        p_m: (3,) point, m.
        start: first segment to consider, in 0 .. K - 2.
    Returns:
        (i, u, d): segment i, parameter u in [0, 1] along it (the point is
        ``(1 - u) path[i] + u path[i + 1]``) and its distance to ``p_m``, m.
    """
    P, p = path_m, np.asarray(p_m, float)

    def on(j: int) -> tuple[float, float]:
        a, ab = P[j], P[j + 1] - P[j]
        L2 = float(ab @ ab)
        u = 0.0 if L2 == 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / L2))
        return float(np.linalg.norm(a + u * ab - p)), u

    i = min(max(int(start), 0), len(P) - 2)
    d, u = on(i)
    while i + 1 < len(P) - 1:
        d2, u2 = on(i + 1)
        if d2 > d:
            break
        i, d, u = i + 1, d2, u2
    return i, u, d


class RecordedWrench:
    """Plays a recorded wrench series. ``series``: (K, 7) rows (t_s, Fx, Fy, Fz, Tx, Ty, Tz) in
    the sensor frame, t strictly increasing.

    By time (default): from the first call on, linear interpolation, held at the ends.

    By position: with ``tip_path_m`` (K, 3), where the simulated tip was at each row (plate
    frame, m), and ``tip``, a callable -> (3,) the streamed tip's position now (plate frame, m),
    each call returns the rows interpolated at the point of the recorded path nearest the tip
    (:func:`nearest_on_path`, searched forward from the last call's segment): the force the
    simulated fork felt where the streamed fork is now, whatever the two time bases. Before the
    tip reaches the recorded path this is the first row, after it the last (held at the ends,
    as by time). It assumes the tip follows the recorded path (the same plan); ``distance_m``
    after each call says how far it was from it.
    """

    def __init__(self, series: np.ndarray, tip_path_m: np.ndarray | None = None,
                 tip: Callable[[], np.ndarray] | None = None):
        s = np.asarray(series, float)
        if s.ndim != 2 or s.shape[1] != 7 or s.shape[0] < 2:
            raise ConfigError(f"a recorded wrench series must be (K >= 2, 7) rows (t, Fx, Fy, Fz, Tx, Ty, Tz), got {s.shape}")
        if not np.all(np.isfinite(s)) or np.any(np.diff(s[:, 0]) <= 0):
            raise ConfigError("a recorded wrench series needs finite values and strictly increasing times")
        self.series = s
        self.path: np.ndarray | None = None
        if tip_path_m is not None:
            path = np.asarray(tip_path_m, float)
            if path.shape != (len(s), 3) or not np.all(np.isfinite(path)):
                raise ConfigError(f"a recorded tip path must be finite ({len(s)}, 3), one position per series row, "
                                  f"got {path.shape}")
            if tip is None:
                raise ConfigError("playing a recorded wrench by position needs tip, the streamed tip's position")
            self.path = path
        self.tip = tip
        self.distance_m = 0.0
        self._seg = 0
        self._t0: float | None = None

    def __call__(self, now_s: float) -> np.ndarray:
        if self.path is not None:
            i, u, self.distance_m = nearest_on_path(self.path, self.tip(), self._seg)  # type: ignore[misc]
            self._seg = i
            return (1.0 - u) * self.series[i, 1:] + u * self.series[i + 1, 1:]
        if self._t0 is None:
            self._t0 = now_s
        t = now_s - self._t0 + self.series[0, 0]
        return np.array([np.interp(t, self.series[:, 0], self.series[:, k]) for k in range(1, 7)])


def save_wrench_record(path, series: np.ndarray, tip_path_m: np.ndarray | None = None) -> None:
    """Write a recorded series (K, 7) and optionally its tip path (K, 3, plate frame, m) to an
    ``.npz`` (arrays ``series`` and ``tip_path_m``; atomically), checked as :class:`RecordedWrench`
    checks them."""
    RecordedWrench(series, tip_path_m, tip=(lambda: np.zeros(3)) if tip_path_m is not None else None)
    buf = io.BytesIO()
    if tip_path_m is None:
        np.savez(buf, series=np.asarray(series, float))
    else:
        np.savez(buf, series=np.asarray(series, float), tip_path_m=np.asarray(tip_path_m, float))
    write_atomic(path, buf.getvalue())


def load_wrench_record(path) -> tuple[np.ndarray, np.ndarray | None]:
    """(series (K, 7), tip path (K, 3) or None) from an ``.npz`` written by :func:`save_wrench_record`.

    Raises:
        ConfigError: the file is not such a record (names the file and what is wrong).
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            if "series" not in z.files:
                raise ConfigError(f"{path}: a wrench record needs an array 'series' (K, 7); it has {', '.join(z.files) or 'none'}")
            series = np.asarray(z["series"], float)
            tip = np.asarray(z["tip_path_m"], float) if "tip_path_m" in z.files else None
    except (OSError, ValueError) as e:
        raise ConfigError(f"{path}: not a wrench record (.npz with 'series' and optional 'tip_path_m'): {e}") from None
    try:
        RecordedWrench(series, tip, tip=(lambda: np.zeros(3)) if tip is not None else None)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    return series, tip


def series_from_mpm(wrench, t0_s: float | None = None) -> np.ndarray:
    """(K, 7) rows (t_s, Fx, Fy, Fz, Tx, Ty, Tz) from the mpm engine's ``scene.wrench()``.

    Duck-typed on its ``t_s`` (K,), ``force_n`` (K, 3) and ``torque_nm`` (K, 3), both in the
    sensor frame, so the bridge does not import the simulator (the hand-off is data). Times are
    made relative to ``t0_s`` (default: the first sample).

    Raises:
        ConfigError: fewer than two samples or mismatched shapes.
    """
    t = np.asarray(wrench.t_s, float)
    f, m = np.asarray(wrench.force_n, float), np.asarray(wrench.torque_nm, float)
    if t.ndim != 1 or len(t) < 2 or f.shape != (len(t), 3) or m.shape != (len(t), 3):
        raise ConfigError(f"mpm wrench: need >= 2 samples with (K,) times and (K, 3) force and torque, "
                          f"got {t.shape}, {f.shape}, {m.shape}")
    t0 = t[0] if t0_s is None else t0_s
    return np.column_stack([t - t0, f, m])


def synthesize_wall_push_series(robot, trajectory, plan, wall_at_m: float, stiffness_n_m: float = 1000.0,
                                release_s: float = 0.05, dt_s: float = 0.002) -> np.ndarray:
    """A SYNTHESIZED stand-in for the mpm engine's fork wrench (not an mpm result): along the
    nominal trajectory, a force against the push direction rising as ``stiffness * (s - wall)``
    once the tip's travel s along the push direction passes the wall, in the push phase only.
    Like a simulation that applies the plan's stop condition, the series ends the push where the
    force first crosses the phase's ``end_force_n``, holds it for four samples and falls to zero
    within ``release_s``.

    Returns:
        (K, 7) rows (t_s, Fx, Fy, Fz, Tx, Ty, Tz), the force in the ft_sensor frame.
    """
    d2 = push_direction(plan)
    push = next(i for i, ph in enumerate(plan.phases) if ph.end_force_n is not None)
    end_force = plan.phases[push].end_force_n
    t = np.arange(0.0, trajectory.t[-1] + dt_s, dt_s)
    q, _, _, seg = trajectory.sample(t)
    phase_of_knot = plan.stacked()["phase_index"]
    phase = phase_of_knot[np.minimum(seg + 1, len(phase_of_knot) - 1)]
    data = mujoco.MjData(robot.model)
    out = np.zeros((len(t), 7))
    out[:, 0] = t
    t_cross = None
    for k in range(len(t)):
        data.qpos[:] = robot.qpos(q[k])
        mujoco.mj_kinematics(robot.model, data)
        tip = robot.plate.to_plate(data.site_xpos[robot.site_tip][None])[0]
        s = float(tip[:2] @ d2)
        mag = stiffness_n_m * max(0.0, s - wall_at_m) if phase[k] == push else 0.0
        if t_cross is None and mag >= end_force:
            t_cross = t[k]
        if t_cross is not None and t[k] > t_cross:
            # held for a few samples, then released: a reader sampling on its own clock (the
            # bridge's cycles are not aligned with this series) must see the crossing too
            late = t[k] - t_cross - 4 * dt_s
            mag = end_force * (1.0 if late <= 0 else max(0.0, 1.0 - late / release_s))
        R = data.site_xmat[robot.site_ft].reshape(3, 3)
        base_dir = robot.plate.rotation() @ np.array([d2[0], d2[1], 0.0])
        out[k, 1:4] = R.T @ (-mag * base_dir)
    return out


def check_wrench_source(ft_source, ft_tip_path_m: np.ndarray | None = None) -> None:
    """The checks of :func:`wrench_source` that need no robot (the HIL runs them before it
    starts a device process, so a bad source is a ConfigError, not a child that fails).

    Raises:
        ConfigError: an unknown ``ft_source`` name, a tip path with a source that is no series,
            or a series (and path) of the wrong shape.
    """
    if ft_tip_path_m is not None and (isinstance(ft_source, str) or callable(ft_source)):
        raise ConfigError("ft_tip_path_m goes with a recorded (K, 7) wrench series, not with "
                          f"ft_source {ft_source!r}")
    if isinstance(ft_source, str):
        if ft_source != "mujoco":
            raise ConfigError(f"ft_source {ft_source!r}: allowed 'mujoco' or a recorded (K, 7) wrench series")
    elif not callable(ft_source):
        RecordedWrench(ft_source, ft_tip_path_m, (lambda: np.zeros(3)) if ft_tip_path_m is not None else None)


def wrench_source(robot, plan, q_full: Callable[[], np.ndarray], ft_source="mujoco", wall_at_m: float | None = None,
                  ft_tip_path_m: np.ndarray | None = None) -> Callable[[float], np.ndarray]:
    """The simulated F/T sensor's source for a HIL run: ``ft_source`` "mujoco" (a
    :class:`MujocoContactWrench` with a wall at ``wall_at_m`` facing the plan's push), a
    recorded (K, 7) series (a :class:`RecordedWrench`, played by the tip's position along
    ``ft_tip_path_m`` when it is given), or a callable(t_s) -> (6,) used as it is.

    Raises:
        ConfigError: an unknown ``ft_source`` name, or a tip path with a source that is no series.
    """
    check_wrench_source(ft_source, ft_tip_path_m)
    if callable(ft_source) and not isinstance(ft_source, str):
        return ft_source
    if isinstance(ft_source, str):
        d = push_direction(plan) if wall_at_m is not None else np.array([1.0, 0.0])
        return MujocoContactWrench(robot, q_full, wall_at_m, d)
    tip = None
    if ft_tip_path_m is not None:
        def tip() -> np.ndarray:
            return robot.plate.to_plate(robot.fk(np.asarray(q_full())).p[None])[0]
    return RecordedWrench(ft_source, ft_tip_path_m, tip)


def no_wrench(t_s: float) -> np.ndarray:
    """A source that feels nothing (a picklable one: it can be sent to the device process)."""
    return np.zeros(6)

