"""Simulate every pre-acquisition candidate from the same start state, batched (REPeat "Sim").

One MPM scene holds the reconstructed plate; K copies of it run together, copy k driven by
candidate k's SkillPlan (one set of kernels, K times the particles). Only what matters is
simulated: the part of each plan that touches food (from just before its first contact phase
to a short settle after its last one, replayed as fast as the food's quasi-static response
allows), the items the fork can disturb (bystanders stay where they are), the part of the
plate where it happens, and each copy only until its own window is over. Each outcome is
rendered once, after the action (render on demand).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

import mpm
from skills import FoodItem, Plate, SkillPlan

# QUALITY and QualitySettings are re-exported: callers and tests take them from here.
from .quality import QUALITY, Quality, QualitySettings  # noqa: F401

PRE_CONTACT_S = 0.05
CHUNK_S = 0.02  # simulated time between checks whether every copy is done, s


@dataclass(frozen=True)
class SimItem:
    """A food item as Real2Sim reconstructed it: particles in the plate frame and a preset."""

    item: FoodItem
    positions_m: np.ndarray  # (N, 3) plate frame
    colors: np.ndarray  # (N, 3) RGB in [0, 1]
    preset: str
    particle_volume_m3: float | None = None

    @classmethod
    def from_content(cls, c) -> SimItem:
        """From a perception.real2sim ItemContent reconstructed with particles."""
        return cls(c.item, c.positions_m, c.colors, c.preset, c.particle_volume_m3)


@dataclass(frozen=True)
class SimOutcome:
    """One candidate after simulation.

    Attributes:
        action: skill name.
        positions_m: (N, 3) all particles after the action, plate frame.
        item_slices: one slice per SimItem into positions.
        rgb, depth: the outcome rendered once from the camera.
        phase_stops: names of phases that ended on their force threshold.
        peak_force_n: largest simulated F/T force magnitude, N.
        sim_time_s: this candidate's share of the batched wall time, s.
        error: why there is no outcome (the candidate is dropped), else None.
        particle_spacing_m: the spacing of the particles the render was drawn from, m (for
            ``perception.Observation.particle_spacing_m``).
        item_map: (H, W) int16, which item (index into item_slices) each pixel of the render
            shows, -1 for none; None when the render came without one.
    """

    action: str
    positions_m: np.ndarray | None
    item_slices: tuple[slice, ...]
    rgb: np.ndarray | None
    depth: np.ndarray | None
    phase_stops: tuple[str, ...] = ()
    peak_force_n: float = 0.0
    sim_time_s: float = 0.0
    error: str | None = None
    particle_spacing_m: float | None = None
    item_map: np.ndarray | None = None


class SimObserver(Protocol):
    """Sees the candidates while they are simulated (e.g. a
    :class:`repeat_feeding.recording.CandidateRecorder`). Scene time = each window plan's time
    until a stop re-bases it, s; positions in the plate frame, m."""

    def wants_frame(self, t_s: float) -> bool: ...  # asked once per chunk for every live copy

    # every live copy when a frame is due, and each copy once more when its window is over

    def frame(self, t_s: float, action: str, positions_m: np.ndarray, colors: np.ndarray,
              pose: mpm.sensor.ForkPose | None) -> None: ...

    def done(self, action: str, wrench: mpm.Wrench, phase_names: tuple[str, ...]) -> None: ...


def contact_window(plan: SkillPlan) -> tuple[float, float]:
    """(start, end) plan times bracketing the plan's contact phases, s."""
    idx = [i for i, p in enumerate(plan.phases) if p.contact]
    if not idx:
        return float(plan.phases[0].t_s[0]), float(plan.phases[-1].t_s[-1])
    first = plan.phases[idx[0]]
    # Start where the fork is just before contact: the last sample of the phase before.
    t0 = float(plan.phases[idx[0] - 1].t_s[-1]) if idx[0] > 0 else float(first.t_s[0]) - PRE_CONTACT_S
    return t0, float(plan.phases[idx[-1]].t_s[-1])


def speedup_for(plan: SkillPlan, quality: Quality | str) -> float:
    """How much faster than planned a candidate's contact window is simulated (>= 1).

    The foods respond quasi-statically to the fork: their elastic wave speeds (6-18 m/s, see
    mpm.foods) are ten or more times the fastest tip speed allowed here, and their plasticity
    is rate-independent (Herschel-Bulkley viscosity aside), so replaying a slow push faster
    mostly saves time steps. What replaying faster does change is inertia: accelerations
    grow with the square of the speed-up. So the speed-up is the largest that keeps the tip's
    peak speed <= ``max_speed_m_s`` and its peak acceleration in contact <= ``max_accel_m_s2``
    (half of gravity: the food the fork carries or pushes is not thrown), at most
    ``max_speedup``.
    """
    q = Quality(quality).settings
    v_peak, a_peak = 0.0, 0.0
    for p in plan.phases:
        if not p.contact or len(p.t_s) < 2:
            continue
        dt = np.diff(p.t_s)
        if np.any(dt <= 1e-9):
            continue
        v = np.diff(p.tip_pos_m, axis=0) / dt[:, None]
        v_peak = max(v_peak, float(np.max(np.linalg.norm(v, axis=1))))
        if len(v) > 1:
            a = np.diff(v, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
            a_peak = max(a_peak, float(np.max(np.linalg.norm(a, axis=1))))
    s = q.max_speedup
    if v_peak > 0:
        s = min(s, q.max_speed_m_s / v_peak)
    if a_peak > 0:
        s = min(s, math.sqrt(q.max_accel_m_s2 / a_peak))
    return float(max(1.0, s))


def window_plan(plan: SkillPlan, speedup: float, settle_s: float) -> tuple[SkillPlan, float]:
    """The plan cut to its contact window, re-timed from 0 and sped up, then ``settle_s`` of
    simulated time for the food to come to rest; and the window's simulated duration, s."""
    t0, t_end = contact_window(plan)
    t1 = t_end + settle_s * speedup
    phases = []
    for p in plan.phases:
        keep = (p.t_s >= t0 - 1e-9) & (p.t_s <= t1 + 1e-9)
        if not np.any(keep):
            continue
        phases.append(dataclasses.replace(p, t_s=(p.t_s[keep] - t0) / speedup, tip_pos_m=p.tip_pos_m[keep],
                                          tip_quat=p.tip_quat[keep], pitch_rad=p.pitch_rad[keep],
                                          roll_rad=p.roll_rad[keep]))
    out = SkillPlan(plan.skill, tuple(phases), plan.params, plan.plate, plan.food)
    return out, (t_end - t0) / speedup + settle_s


def rim_top(plate: Plate) -> float:
    """Height of the plate's rim top above the plate surface, plus a margin, m."""
    return plate.rim_height_m + 0.01


#: How far beyond the fork's path (the tip's xy box, widened by the fork head and the pushed
#: item's own size) a bystander item must stay to be left out of a candidate's simulation, m.
REACH_MARGIN_M = 0.015
FORK_HALF_WIDTH_M = 0.02  # the tines' half span plus the neck, m (mpm's FLAIR fork shape)


def _food_size(plan: SkillPlan) -> float:
    """Largest horizontal extent of the food the plan was made for, m (0 if unknown)."""
    return float(max((plan.food or {}).get("extent_m", [0.0])))


def _box(xy: np.ndarray, grow: float) -> np.ndarray:
    return np.concatenate([xy.min(axis=0) - grow, xy.max(axis=0) + grow])


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all(a[:2] <= b[2:]) and np.all(b[:2] <= a[2:]))


def reach(items: list[SimItem], plan: SkillPlan) -> tuple[int, ...]:
    """Indices of the items a candidate can disturb: the food it was made for, any item near
    the fork's path or near where that food can be carried (its footprint moved along with the
    fork, at most), and (transitively) any item touching those.

    An item outside every reach is a bystander: the fork and the moving food never come near
    it, so simulating it changes nothing but the cost (and its stiffness may set the time step
    of the whole scene). Bystanders stay where they are in the outcome.
    """
    tip = plan.stacked()["tip_pos_m"][:, :2]
    boxes = [_box(s.positions_m[:, :2], 0.0) for s in items]
    zones = [_box(tip, FORK_HALF_WIDTH_M)]
    target = _target(items, plan)
    if target is not None:
        contact = [p for p in plan.phases if p.contact]
        start = (contact[0] if contact else plan.phases[0]).tip_pos_m[0, :2]
        d = tip - start
        zones.append(boxes[target] + np.concatenate([d.min(axis=0), d.max(axis=0)]))
    inside = {k for k, b in enumerate(boxes) if any(_overlap(b, _grow(z, REACH_MARGIN_M)) for z in zones)}
    if target is not None:
        inside.add(target)
    grown = True
    while grown:  # an item pressed against a reached one can be moved by it
        grown = False
        for k, b in enumerate(boxes):
            if k not in inside and any(_overlap(_grow(b, REACH_MARGIN_M), boxes[j]) for j in inside):
                inside.add(k)
                grown = True
    return tuple(sorted(inside))


def _grow(box: np.ndarray, by: float) -> np.ndarray:
    return box + np.array([-by, -by, by, by])


def _target(items: list[SimItem], plan: SkillPlan) -> int | None:
    """The item the plan was made for: the one whose centroid is nearest the plan's food."""
    if not plan.food or "centroid_m" not in plan.food or not items:
        return None
    c = np.asarray(plan.food["centroid_m"], dtype=float)[:2]
    return int(np.argmin([np.linalg.norm(s.positions_m[:, :2].mean(axis=0) - c) for s in items]))


def build_scene(items: list[SimItem], plate: Plate, quality: Quality | str, arch: str, batch: int, seed: int = 0,
                top_m: float = 0.08, xy_box: np.ndarray | None = None) -> tuple[mpm.Scene, list[mpm.Body]]:
    """An MPM scene of the plate with the items' particles (plate frame = scene frame).

    ``top_m`` is the highest point anything reaches (food or fork), m; ``xy_box`` (x0, y0, x1,
    y1), m, limits the domain to the part of the plate where something happens (default: the
    whole plate). Both keep the grid small.
    """
    quality = Quality(quality)
    q = quality.settings
    pad = 5 * q.dx_m  # the engine keeps a few wall cells free at each side
    r = _half_width(plate, quality)
    lo, hi = np.array([-r, -r]), np.array([r, r])
    if xy_box is not None:
        lo, hi = np.maximum(lo, np.asarray(xy_box[:2]) - pad), np.minimum(hi, np.asarray(xy_box[2:]) + pad)
    scene = mpm.Scene(lower=(lo[0], lo[1], -0.006 - pad), upper=(hi[0], hi[1], top_m + pad), dx=q.dx_m, arch=arch,
                      seed=seed, batch=batch, cfl=q.cfl)
    # A thin SDF plate leaks particles at coarse grids: make it (and its rim) >= 2 cells thick.
    scene.add_plate(Plate(plate.radius_m, plate.rim_height_m), rim_width_m=max(0.008, 2 * q.dx_m),
                    thickness_m=max(0.004, 2 * q.dx_m))
    bodies: list[mpm.Body] = []
    for s in items:
        preset = mpm.foods.get(s.preset)
        mats = [c.material for c in preset.components]
        frac = np.array([c.fraction for c in preset.components])
        rng = np.random.default_rng(seed + len(bodies))
        idx = rng.choice(len(mats), size=len(s.positions_m), p=frac / frac.sum()) if len(mats) > 1 else None
        bodies.append(scene.add_particles(mats[0], s.positions_m, s.particle_volume_m3, s.colors, name=s.preset,
                                          materials=mats if idx is not None else None, material_index=idx))
    return scene, bodies


def _half_width(plate: Plate, quality: Quality | str) -> float:
    """Half the side of the uncropped domain: the plate, its rim and the wall cells, m."""
    return plate.radius_m + 0.012 + 5 * Quality(quality).settings.dx_m


def _at_a_cut_edge(scene, x: np.ndarray, plate: Plate, quality: Quality | str) -> bool:
    """Whether particles came within the wall cells of a side where the domain was cropped:
    there the engine's wall would have held food the real plate does not."""
    full = _half_width(plate, quality)
    band = (mpm.engine.WALL_CELLS + 2) * scene.dx
    lo, hi = scene.lower[:2], scene.upper[:2]
    near_lo = (x[:, :2] < lo + band) & (lo > -full + 1e-9)
    near_hi = (x[:, :2] > hi - band) & (hi < full - 1e-9)
    return bool(np.any(near_lo | near_hi))


def simulate_candidates(items: list[SimItem], plate: Plate, plans: dict[str, SkillPlan], camera: mpm.Camera,
                        quality: Quality | str = Quality.FAST, arch: str = "auto", seed: int = 0,
                        observer: SimObserver | None = None) -> list[SimOutcome]:
    """Run the candidate plans from the same start state, batched, and render each outcome once.

    All candidates run as copies of one scene holding the items any of them can disturb (see
    :func:`reach`), cropped to where they act; a copy is frozen as soon as its own window is
    over, so a short cut costs no more next to a long push than alone. Returns one SimOutcome
    per plan, in the order of ``plans``, with every item's particles (bystanders where they
    were). A diverged simulation drops the candidates with the reason; the caller goes on.
    ``observer`` sees every live copy's particles when it wants a frame, and each copy's
    wrench when the batch is done.
    """
    quality = Quality(quality)  # ValueError naming the allowed qualities
    q = quality.settings
    # the scene's default particle volume, made explicit: the renderer sizes splats from it
    items = [s if s.particle_volume_m3 else replace(s, particle_volume_m3=(q.dx_m / 2) ** 3) for s in items]
    windowed = {a: window_plan(p, speedup_for(p, quality), q.settle_s) for a, p in plans.items()}
    sel = tuple(sorted(set().union(*(reach(items, w) for w, _ in windowed.values())))) if windowed else ()
    if not sel:  # the fork touches nothing: every outcome is the start state
        return [_unchanged(items, a, camera, plate) for a in plans]
    out = {o.action: o for o in _simulate_batch(items, sel, plate, windowed, camera, quality, arch, seed, observer)}
    return [out[a] for a in plans]


def _slices(items: list[SimItem]) -> tuple[slice, ...]:
    ends = np.cumsum([0] + [len(s.positions_m) for s in items])
    return tuple(slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:], strict=True))


def render_items(positions_m: np.ndarray, items: list[SimItem], camera, plate: Plate):
    """The Sim2Real observation of every item's particles on the plate (bystanders included),
    in the camera's plate frame; its ``particle_spacing_m`` is the particles' mean spacing."""
    return render_outcome(positions_m, items, camera, plate)[0]


def render_outcome(positions_m: np.ndarray, items: list[SimItem], camera, plate: Plate):
    """:func:`render_items`, plus the (H, W) int16 item map: the index (into ``items``) of the
    item whose particle each pixel shows, -1 where the plate or nothing is seen."""
    from perception.sim2real import SceneState, sim2real_indexed

    col = np.concatenate([s.colors for s in items])
    spacing = np.concatenate([np.full(len(s.positions_m), np.cbrt(_particle_volume(s))) for s in items])
    obs, index = sim2real_indexed(SceneState(positions_m, col, float(np.mean(spacing)) ** 3, plate), camera)
    owner = np.repeat(np.arange(len(items), dtype=np.int16), [len(s.positions_m) for s in items])
    item_map = np.where(index >= 0, owner[np.maximum(index, 0)], -1).astype(np.int16)
    return obs, item_map


def _particle_volume(s: SimItem) -> float:
    if s.particle_volume_m3 is None:
        raise ValueError(f"the {s.preset} item has no particle volume: render it from a Real2Sim item made with particles")
    return s.particle_volume_m3


def _unchanged(items, action, camera, plate) -> SimOutcome:
    pos = np.concatenate([s.positions_m for s in items])
    o, item_map = render_outcome(pos, items, camera, plate)
    return SimOutcome(action, pos, _slices(items), o.rgb, o.depth, particle_spacing_m=o.particle_spacing_m,
                      item_map=item_map)


def _observe(observer: SimObserver | None, scene: mpm.Scene, actions: list[str], live: list[int],
             colors: np.ndarray) -> None:
    if observer is None or not observer.wants_frame(scene.time):
        return
    for k in live:
        observer.frame(scene.time, actions[k], scene.positions(copy=k), colors, scene.fork_pose(k))


def _simulate_batch(items, sel, plate, windowed, camera, quality, arch, seed, observer=None) -> list[SimOutcome]:
    actions = list(windowed)
    sim = [items[k] for k in sel]
    duration = max(d for _, d in windowed.values())
    # Highest food or fork-tip point, plus room for the fork head above the tip and for splashes.
    top = max([float(np.max(s.positions_m[:, 2])) for s in sim] +
              [float(np.max(w.stacked()["tip_pos_m"][:, 2])) for w, _ in windowed.values()]) + 0.03
    # Sideways: the simulated items and the fork paths, with room for the pushed food ahead of
    # the fork (food that reaches a cropped side anyway drops that candidate with the reason).
    push = max(_food_size(w) for w, _ in windowed.values())
    xy = np.concatenate([s.positions_m[:, :2] for s in sim] + [w.stacked()["tip_pos_m"][:, :2] for w, _ in windowed.values()])
    box = _box(xy, FORK_HALF_WIDTH_M + push + REACH_MARGIN_M)
    scene, bodies = build_scene(sim, plate, quality, arch, batch=len(actions), seed=seed,
                                top_m=max(top, rim_top(plate)), xy_box=box)
    plans = [windowed[a][0] for a in actions]
    scene.add_fork(plans, start_s=0.0)
    ends = [windowed[a][1] for a in actions]  # window plan time = scene time until a stop re-bases it
    spent = [0.0] * len(actions)  # wall time while each copy was live, shared among the live
    colors = scene.colors() if observer is not None else np.zeros((0, 3))
    errors: dict[int, str] = {}
    # Each copy runs until its fork has played its window; a push that meets the wall early
    # ends its phase there (the stop re-bases the plan), so it finishes early too. A copy that
    # diverges is frozen with the reason; the others go on (their grids are their own).
    while True:
        for k in range(len(actions)):
            if not scene.frozen(k) and (scene.fork_plan_time(k) >= ends[k] or scene.time >= duration):
                scene.freeze(k)
                if observer is not None:  # each copy's end state, whatever the frame rate
                    observer.frame(scene.time, actions[k], scene.positions(copy=k), colors, scene.fork_pose(k))
        live = [k for k in range(len(actions)) if not scene.frozen(k)]
        _observe(observer, scene, actions, live, colors)
        if not live:
            break
        t = time.perf_counter()
        try:
            scene.run(CHUNK_S)
        except mpm.SimulationDiverged as e:
            errors[e.copy] = f"simulation diverged: {e}"
            scene.freeze(e.copy)
        for k in live:
            spent[k] += (time.perf_counter() - t) / len(live)
    if observer is not None:
        for k, a in enumerate(actions):
            observer.done(a, scene.wrench(copy=k), tuple(p.name for p in plans[k].phases))
    out = []
    for k, a in enumerate(actions):
        if k in errors:
            out.append(SimOutcome(a, None, (), None, None, sim_time_s=spent[k], error=errors[k]))
            continue
        moved = scene.positions(copy=k)
        if _at_a_cut_edge(scene, moved, plate, quality):
            out.append(SimOutcome(a, None, (), None, None, sim_time_s=spent[k],
                                  error="food reached the edge of the simulated part of the plate"))
            continue
        per_item = [s.positions_m for s in items]
        for j, b in zip(sel, bodies, strict=True):
            per_item[j] = moved[b.slice]
        pos = np.concatenate(per_item)
        o, item_map = render_outcome(pos, items, camera, plate)
        w = scene.wrench(copy=k)
        fmag = np.linalg.norm(np.asarray(w.force_n), axis=1) if len(w.t_s) else np.zeros(1)
        stops = tuple(e.phase for e in w.events if e.kind == "end_force")
        out.append(SimOutcome(a, pos, _slices(items), o.rgb, o.depth, stops, float(np.max(fmag)), spent[k],
                              particle_spacing_m=o.particle_spacing_m, item_map=item_map))
    return out
