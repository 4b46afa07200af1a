"""Rerun recordings of a REPeat run: what the robot saw, what it simulated, what it chose.

A :class:`Recorder` writes one ``.rrd`` file (open it with ``rerun FILE.rrd``, or in Rerun's web
viewer). Entity paths, all in the plate frame (m):

- ``plate/camera``: the camera pose (``Transform3D``, camera -> plate) and its intrinsics
  (``Pinhole``); ``plate/camera/rgb``, ``plate/camera/depth`` (m) and
  ``plate/camera/segmentation`` (one class id per food class, labelled);
- ``plate/camera/items`` (2-D boxes) and ``plate/items`` (3-D boxes): each item with its class,
  environment and bite size;
- ``candidates/item<k>/<action>/particles``: the simulated particles over ``sim_time`` (s of
  scene time), coloured as rendered; ``.../fork`` the fork's pose with its tines, head bar and
  neck; ``.../wrench/{fx,fy,fz,magnitude,tx,ty,tz}`` the simulated F/T wrench (N, N m, sensor
  frame) and ``.../phases`` the phase boundaries as text events; ``.../outcome`` the rendered
  outcome and ``.../success`` the re-predicted success per acquisition skill;
- ``plan``: the chosen plan of every item as a text document, and ``plan/item<k>/<skill>`` the
  tip path of each chosen step.

Rerun's SDK encodes and writes on its own threads, so logging costs the caller little; the
particles are logged at ``rate_hz`` of simulated time at most (each frame is a copy of every
particle of every candidate). Rerun (``rerun-sdk``) is the optional extra ``.[viz]``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from skills import FOOD_CLASSES, UNKNOWN_FOOD, fork

if TYPE_CHECKING:
    import mpm
    from skills import FoodItem, SkillPlan

INSTALL_HINT = "pip install 'repeat-feeding[viz]'  (or: pip install -c constraints.txt 'rerun-sdk[catalog]')"
APPLICATION_ID = "repeat-feeding"
SIM_TIME = "sim_time"  # timeline of the simulated candidates: scene time, s
DEFAULT_RATE_HZ = 10.0
#: every food class's id in the segmentation image (0: no food)
CLASS_IDS: dict[str, int] = {c: i + 1 for i, c in enumerate((*FOOD_CLASSES, UNKNOWN_FOOD))}


class RecordingUnavailable(RuntimeError):
    """Rerun is not installed (the ``.[viz]`` extra)."""


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError as e:
        raise RecordingUnavailable(f"--record needs Rerun, which is not installed: {INSTALL_HINT}") from e
    return rr


def check_available() -> None:
    """Raise :class:`RecordingUnavailable` (with the install command) without Rerun."""
    _rerun()


@dataclass(frozen=True)
class RecordOptions:
    """Where to record and how often.

    Attributes:
        path: the ``.rrd`` file.
        rate_hz: the most particle frames (and, for HIL, time-series samples) per second of
            the recorded clock, Hz (> 0).
    """

    path: Path
    rate_hz: float = DEFAULT_RATE_HZ

    def __post_init__(self) -> None:
        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise ValueError(f"record rate = {self.rate_hz!r} Hz: must be a positive number")
        if self.path.suffix != ".rrd":
            raise ValueError(f"record file {str(self.path)!r}: must end in .rrd")


class Recorder:
    """One Rerun recording file (see the module docstring for what goes where).

    Args:
        options: the file and rate.
    Raises:
        RecordingUnavailable: Rerun is not installed.
    """

    def __init__(self, options: RecordOptions) -> None:
        rr = _rerun()
        self.rr = rr
        self.options = options
        options.path.parent.mkdir(parents=True, exist_ok=True)
        self.stream = rr.RecordingStream(APPLICATION_ID)
        self.stream.save(str(options.path))
        self._candidates: list[str] = []  # entity paths of the simulated candidates, in order
        self._observed = False
        self.stream.log("plate", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    def plate_outline(self, radius_m: float, rim_height_m: float) -> None:
        """The plate's inner edge and the top of its rim (circles in the plate frame), m."""
        a = np.linspace(0.0, 2 * np.pi, 73)
        ring = np.stack([radius_m * np.cos(a), radius_m * np.sin(a), np.zeros_like(a)], axis=1)
        top = ring + [0.0, 0.0, rim_height_m]
        self.stream.log("plate/outline", self.rr.LineStrips3D([ring, top], radii=0.0005, colors=(120, 120, 130)),
                        static=True)

    # -- what the robot saw -----------------------------------------------------------
    def observation(self, obs: Any) -> None:
        """A perception.Observation: RGB, depth (m), intrinsics and the camera pose."""
        rr = self.rr
        self._observed = True
        h, w = obs.depth.shape
        T = np.asarray(obs.camera_pose, dtype=float)
        self.stream.log("plate/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
        self.stream.log("plate/camera", rr.Pinhole(image_from_camera=np.asarray(obs.K, dtype=float), resolution=[w, h]), static=True)
        self.stream.log("plate/camera/rgb", rr.Image(np.ascontiguousarray(obs.rgb)), static=True)
        self.stream.log("plate/camera/depth", rr.DepthImage(np.asarray(obs.depth, dtype=np.float32), meter=1.0), static=True)

    def segmentation(self, instances: list, items: list[FoodItem], shape: tuple[int, int]) -> None:
        """The segmentation (class ids labelled with the food classes) and the items.

        Args:
            instances: perception's instances (``mask`` (H, W) bool, ``label``, ``confidence``).
            items: the FoodItem of each instance, in the same order.
            shape: (H, W) of the image, px.
        """
        rr = self.rr
        self.stream.log("plate/camera/segmentation", rr.AnnotationContext(
            [(0, "no food", (0, 0, 0))] + [(i, c) for c, i in CLASS_IDS.items()]), static=True)
        seg = np.zeros(shape, np.uint16)
        boxes, labels = [], []
        for inst, item in zip(instances, items, strict=True):
            seg[inst.mask] = CLASS_IDS.get(item.food_class, CLASS_IDS[UNKNOWN_FOOD])
            ys, xs = np.nonzero(inst.mask)
            if len(xs):
                boxes.append((xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1))
                labels.append(item_label(item))
        self.stream.log("plate/camera/segmentation", rr.SegmentationImage(seg), static=True)
        if boxes:
            self.stream.log("plate/camera/items", rr.Boxes2D(array=np.array(boxes, float), array_format=rr.Box2DFormat.XYWH,
                                                              labels=labels), static=True)
        if items:
            self.stream.log("plate/items", rr.Boxes3D(
                centers=[(it.centroid_m[0], it.centroid_m[1], it.centroid_m[2] + it.height_m / 2) for it in items],
                half_sizes=[(it.extent_m[0] / 2, it.extent_m[1] / 2, it.height_m / 2) for it in items],
                rotation_axis_angles=[rr.RotationAxisAngle(axis=(0, 0, 1), radians=it.major_axis_rad) for it in items],
                labels=[item_label(it) for it in items]), static=True)

    # -- what it simulated ------------------------------------------------------------
    def candidates_of(self, item_index: int) -> CandidateRecorder:
        """The observer :func:`repeat_feeding.simulate.simulate_candidates` logs item k's
        candidates through."""
        return CandidateRecorder(self, f"candidates/item{item_index}")

    def outcomes(self, item_index: int, outcomes: dict[str, Any], candidates: tuple, acquisitions: tuple[str, ...]) -> None:
        """Each simulated candidate's rendered outcome and its re-predicted success.

        Args:
            outcomes: action -> SimOutcome (``rgb`` (H, W, 3) uint8 or None).
            candidates: the Decision's Candidates (``action``, ``success`` per acquisition or None).
            acquisitions: the acquisition skills the success arrays are over.
        """
        rr = self.rr
        base = f"candidates/item{item_index}"
        for a, o in outcomes.items():
            if o.rgb is not None:
                self.stream.log(f"{base}/{a}/outcome", rr.Image(np.ascontiguousarray(o.rgb)), static=True)
        for c in candidates:
            if c.success is None:
                self.stream.log(f"{base}/{c.action}/success", rr.TextDocument(f"no outcome: {c.error}"), static=True)
                continue
            self.stream.log(f"{base}/{c.action}/success", rr.BarChart(np.asarray(c.success, dtype=float)), static=True)
            text = ", ".join(f"{s} {v:.2f}" for s, v in zip(acquisitions, np.asarray(c.success), strict=False))
            self.stream.log(f"{base}/{c.action}/success_text", rr.TextDocument(text), static=True)

    # -- what it chose ----------------------------------------------------------------
    def plan(self, lines: list[str], paths: dict[str, SkillPlan]) -> None:
        """The chosen plan: its summary (one line per step) and each chosen step's tip path.

        Args:
            lines: the summary, one line each.
            paths: ``item<k>/<skill>`` -> the step's SkillPlan.
        """
        rr = self.rr
        self.stream.log("plan", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.TEXT), static=True)
        for key, p in paths.items():
            self.stream.log(f"plan/{key}", rr.LineStrips3D([p.stacked()["tip_pos_m"]], radii=0.0008, labels=[key]), static=True)

    def blueprint(self) -> Any:
        """The viewer's layout: the camera's images and the plan beside one 3-D tab per simulated
        candidate (its particles and fork on the plate) and the candidates' force plots."""
        import rerun.blueprint as rrb

        left = rrb.Vertical(rrb.Spatial2DView(origin="plate/camera", name="camera"),
                            rrb.TextDocumentView(origin="plan", name="plan"))
        parts: list[Any] = [left]
        if self._candidates:
            tabs = [rrb.Spatial3DView(origin=c, contents=["$origin/**", "/plate/outline", "/plate/items"],
                                      name=c.removeprefix("candidates/")) for c in self._candidates]
            plots = [rrb.TimeSeriesView(origin=f"{c}/wrench", name=f"{c.removeprefix('candidates/')} force")
                     for c in self._candidates]
            parts.append(rrb.Vertical(rrb.Tabs(*tabs), rrb.Tabs(*plots), row_shares=[3, 1]))
        else:
            parts.append(rrb.Spatial3DView(origin="/", name="3-D"))
        return rrb.Blueprint(rrb.Horizontal(*parts, column_shares=[1, 2]), collapse_panels=False)

    def close(self) -> None:
        """Send the layout (a REPeat run's; other recordings keep the viewer's own), write what
        is buffered and close the file."""
        if self._observed:
            self.stream.send_blueprint(self.blueprint())
        self.stream.flush()
        self.stream.disconnect()


class RateGate:
    """At most one sample per period of a clock: ``due(t)`` is True for the first time at or
    after each multiple of ``1 / rate_hz``, s."""

    def __init__(self, rate_hz: float) -> None:
        self.period_s = 1.0 / rate_hz
        self._next_t = 0.0

    def due(self, t_s: float) -> bool:
        if t_s + 1e-9 < self._next_t:
            return False
        self._next_t = (math.floor(t_s / self.period_s + 1e-9) + 1) * self.period_s
        return True


class CandidateRecorder:
    """Logs one item's simulated candidates (the observer of ``simulate_candidates``)."""

    def __init__(self, recorder: Recorder, base: str) -> None:
        self.rec = recorder
        self.base = base
        self._gate = RateGate(recorder.options.rate_hz)
        self._shapes: set[str] = set()

    def wants_frame(self, t_s: float) -> bool:
        """Whether a frame at scene time t_s is due (the rate limit), s."""
        return self._gate.due(t_s)

    def frame(self, t_s: float, action: str, positions_m: np.ndarray, colors: np.ndarray,
              pose: mpm.sensor.ForkPose | None) -> None:
        """One candidate's particles (N, 3) m and colours (N, 3) in [0, 1] at scene time t_s,
        with the fork's pose (None: no fork)."""
        rr, st = self.rec.rr, self.rec.stream
        st.set_time(SIM_TIME, duration=float(t_s))
        path = f"{self.base}/{action}"
        if path not in self.rec._candidates:
            self.rec._candidates.append(path)
        st.log(f"{path}/particles", rr.Points3D(np.asarray(positions_m, np.float32),
                                                colors=(np.clip(colors, 0, 1) * 255).astype(np.uint8), radii=0.0008))
        if pose is not None:
            if path not in self._shapes:
                self._log_fork_shape(f"{path}/fork")
                self._shapes.add(path)
            st.log(f"{path}/fork", rr.Transform3D(translation=pose.tip_pos_m, mat3x3=pose.tip_R))

    def done(self, action: str, wrench: mpm.Wrench, phase_names: tuple[str, ...]) -> None:
        """One candidate's simulated F/T wrench (force N, torque N m, sensor frame) and its phase
        boundaries."""
        rr, st = self.rec.rr, self.rec.stream
        path = f"{self.base}/{action}"
        t = np.asarray(wrench.t_s, dtype=float)
        if len(t):
            f = np.asarray(wrench.force_n, dtype=float)
            times = rr.TimeColumn(SIM_TIME, duration=t)
            for i, axis in enumerate(("fx", "fy", "fz")):
                st.send_columns(f"{path}/wrench/{axis}", indexes=[times], columns=rr.Scalars.columns(scalars=f[:, i]))
            st.send_columns(f"{path}/wrench/magnitude", indexes=[times],
                            columns=rr.Scalars.columns(scalars=np.linalg.norm(f, axis=1)))
            tq = np.asarray(wrench.torque_nm, dtype=float)
            for i, axis in enumerate(("tx", "ty", "tz")):
                st.send_columns(f"{path}/wrench/{axis}", indexes=[times], columns=rr.Scalars.columns(scalars=tq[:, i]))
            ph = np.asarray(wrench.phase_index)
            for k in np.concatenate([[0], np.flatnonzero(np.diff(ph) != 0) + 1]):
                name = phase_names[ph[k]] if 0 <= ph[k] < len(phase_names) else str(ph[k])
                st.set_time(SIM_TIME, duration=float(t[k]))
                st.log(f"{path}/phases", rr.TextLog(f"phase {name} begins", level=rr.TextLogLevel.INFO))
        for e in wrench.events:
            st.set_time(SIM_TIME, duration=float(e.t_s))
            st.log(f"{path}/phases", rr.TextLog(f"{e.kind}: {e.phase}", level=rr.TextLogLevel.WARN))

    def _log_fork_shape(self, path: str) -> None:
        rr, st = self.rec.rr, self.rec.stream
        strips = [np.array([c.a_m, c.b_m]) for c in (*fork.tines(), fork.neck())]
        radii = [c.radius_m for c in (*fork.tines(), fork.neck())]
        st.log(f"{path}/tines", rr.LineStrips3D(strips, radii=radii, colors=(190, 190, 200)), static=True)
        hb = fork.head_bar()
        st.log(f"{path}/head_bar", rr.Boxes3D(centers=[hb.center_m], half_sizes=[hb.half_m], colors=(190, 190, 200),
                                               fill_mode=rr.components.FillMode.Solid), static=True)


HIL_TIME = "hil_time"  # timeline of a HIL session: bridge clock since its first cycle, s
VALIDATE_TIME = "trajectory_time"  # timeline of a validated trajectory, s


def record_trajectory(recorder: Recorder, robot: Any, trajectory: Any, plan: SkillPlan | None = None,
                      base: str = "robot") -> int:
    """A validated joint trajectory: every geom of the robot's MuJoCo model (the arm and the
    utensil) as a primitive or mesh, moving along it at the recorder's rate, and the plan's tip
    path. Returns the number of frames.

    Args:
        robot: a :class:`robots.Robot` (``model``, ``qpos_idx``).
        trajectory: its :class:`robots.JointTrajectory` (``t`` (T,) s, ``sample``).
        plan: the SkillPlan validated (its tip path is drawn), or None.
    """
    import mujoco

    rr, st = recorder.rr, recorder.stream
    m = robot.model
    d = mujoco.MjData(m)
    shown = []
    for g in range(m.ngeom):
        kind = int(m.geom_type[g])
        size = m.geom_size[g]
        rgba = (np.clip(m.geom_rgba[g], 0, 1) * 255).astype(np.uint8)
        path = f"{base}/geom{g}"
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            arch = rr.Boxes3D(half_sizes=[size], colors=[rgba], fill_mode=rr.components.FillMode.Solid)
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            arch = rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[rgba], fill_mode=rr.components.FillMode.Solid)
        elif kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            arch = rr.Ellipsoids3D(half_sizes=[size], colors=[rgba], fill_mode=rr.components.FillMode.Solid)
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:  # MuJoCo's is centred, Rerun's starts at the origin
            arch = rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]], colors=[rgba])
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            arch = rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[rgba])
        elif kind == mujoco.mjtGeom.mjGEOM_MESH:
            mid = int(m.geom_dataid[g])
            v0, nv = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
            f0, nf = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
            arch = rr.Mesh3D(vertex_positions=m.mesh_vert[v0:v0 + nv], triangle_indices=m.mesh_face[f0:f0 + nf],
                             albedo_factor=rgba)
        else:  # planes and height fields: the floor, not the robot
            continue
        st.log(path, arch, static=True)
        shown.append((g, path))
    t = np.asarray(trajectory.t, dtype=float)
    times = np.arange(t[0], t[-1] + 1e-9, 1.0 / recorder.options.rate_hz)
    q, _, _, _ = trajectory.sample(times)
    for ti, qi in zip(times, q, strict=True):
        st.set_time(VALIDATE_TIME, duration=float(ti - t[0]))
        d.qpos[robot.qpos_idx] = qi
        mujoco.mj_kinematics(m, d)
        for g, path in shown:
            st.log(path, rr.Transform3D(translation=d.geom_xpos[g], mat3x3=d.geom_xmat[g].reshape(3, 3)))
    if plan is not None:
        st.log(f"{base}/plan_tip_path", rr.LineStrips3D([plan.stacked()["tip_pos_m"]], radii=0.0008), static=True)
    return len(times)


def record_hil_session(recorder: Recorder, session_dir: Path, run: str) -> int:
    """A HIL session from its log (after the run: nothing is logged from the control loop):
    the setpoints (rad), the measured F/T force (N), the utensil heartbeats' ages (s), the phase
    and every stop, over the bridge clock. Cycles are kept at the recorder's rate, and every
    cycle with a new stop decision. Returns the number of cycles logged.

    Raises:
        FileNotFoundError: no session log in ``session_dir``.
    """
    import json

    from hw_bridge.records import CYCLES_FILE

    rr, st = recorder.rr, recorder.stream
    path = Path(session_dir) / CYCLES_FILE
    if not path.is_file():  # a session that ended in a crash keeps its log under the .part name
        path = path.with_name(f"{CYCLES_FILE}.part")
    if not path.is_file():
        raise FileNotFoundError(f"{Path(session_dir) / CYCLES_FILE}: no cycle log of the HIL run")
    base = f"hil/{run}"
    # a half-written last line (a crash) is left out, as the replay leaves it out
    recs = [json.loads(line) for line in path.read_text().split("\n")[:-1] if line.strip()]
    if not recs:
        return 0
    t0 = float(recs[0]["t_s"])
    gate = RateGate(recorder.options.rate_hz)
    kept = []
    for r in recs:
        t = float(r["t_s"]) - t0
        new_stop = r["decision"]["new"] and r["decision"]["kind"] != "none"
        if gate.due(t) or new_stop:
            kept.append((t, r))
    times = rr.TimeColumn(HIL_TIME, duration=np.array([t for t, _ in kept]))
    sp = np.array([r["sp_q"] for _, r in kept], dtype=float)
    for j in range(sp.shape[1]):
        st.send_columns(f"{base}/setpoint/q{j}", indexes=[times], columns=rr.Scalars.columns(scalars=sp[:, j]))
    force = np.array([r["inputs"]["force_n"] for _, r in kept], dtype=float)
    st.send_columns(f"{base}/ft/force", indexes=[times], columns=rr.Scalars.columns(scalars=force))
    phase = np.array([r["inputs"]["phase"] for _, r in kept], dtype=float)
    st.send_columns(f"{base}/phase", indexes=[times], columns=rr.Scalars.columns(scalars=phase))
    hb = np.array([[np.nan if a is None else a for a in r["inputs"]["hb_age_s"]] for _, r in kept], dtype=float)
    for j in range(hb.shape[1]):
        st.send_columns(f"{base}/heartbeat/axis{j}_age_s", indexes=[times], columns=rr.Scalars.columns(scalars=hb[:, j]))
    for t, r in kept:
        dec = r["decision"]
        if dec["new"] and dec["kind"] != "none":
            st.set_time(HIL_TIME, duration=t)
            level = rr.TextLogLevel.ERROR if dec["kind"] == "safety_stop" else rr.TextLogLevel.INFO
            st.log(f"{base}/stops", rr.TextLog(f"cycle {r['k']}: {dec['kind']} ({dec['cause']}) {dec['detail']}",
                                               level=level))
    return len(kept)


def item_label(item: FoodItem) -> str:
    """``k: class (environment, bite-sized or not)``."""
    return f"{item.item_id}: {item.food_class} ({item.environment}, {'bite' if item.bite_sized else 'not a bite'})"
