"""The REPeat loop on a plate observation: perceive -> predict -> (Real2Sim -> simulate
candidates -> Sim2Real -> re-segment -> re-predict) -> choose -> validate.

:mod:`repeat_feeding.decision` holds the rule; this module supplies its real parts: the
perception pipeline, the success predictor, the batched MPM simulation and kinematic
validation on the chosen robot.
"""
from __future__ import annotations

import enum
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

import robots
from robots.validation_cases import plan_skill
from skills import UNKNOWN_FOOD, FoodItem, Plate, SkillKind, SkillPlan

from .decision import ACQUISITION_ACTIONS, PRE_ACQUISITION_ACTIONS, Candidate, Decision, decide
from .quality import Quality
from .simulate import SimItem, SimOutcome, simulate_candidates

if TYPE_CHECKING:
    from .recording import Recorder

PLAN_SCHEMA_VERSION = 1
#: A re-segmented outcome instance belongs to the target item when it is of the target's food
#: class and its centroid lies within this distance of the target's simulated particles (a cut
#: makes two pieces nearby), m.
MATCH_RADIUS_M = 0.04
#: ... or when it lies within this distance of one of the target's particles (a corner cut off a
#: large item lies further from the item's centroid than MATCH_RADIUS_M, but on its particles), m.
ON_ITEM_RADIUS_M = 0.008


@dataclass(frozen=True)
class LoopConfig:
    """Settings of one REPeat run.

    Attributes:
        robot: embodiment name (robots.available()).
        threshold: direct acquisition at or above this predicted success (paper: 0.7).
        quality: simulation resolution, a :class:`~repeat_feeding.quality.Quality` (its string,
            "fast" or "full", is taken too).
        arch: Taichi arch: "auto", "cpu" or "gpu" (= CUDA, else Vulkan).
        checkpoint: SPANet-soft checkpoint path, or None for the feature prior.
        candidates: pre-acquisition actions to simulate.
        seed: seed of every random choice.
    """

    robot: str = "kinova_gen3_7dof"
    threshold: float = 0.7
    quality: Quality = Quality.FAST
    arch: str = "auto"
    checkpoint: str | None = None
    candidates: tuple[str, ...] = PRE_ACQUISITION_ACTIONS
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "quality", Quality(self.quality))  # ValueError naming the allowed ones
        if self.arch not in ("auto", "cpu", "gpu"):
            raise ValueError(f"arch = {self.arch!r}; allowed: auto, cpu, gpu")
        if not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"threshold = {self.threshold} must be in (0, 1]")
        unknown = set(self.candidates) - set(PRE_ACQUISITION_ACTIONS)
        if unknown:
            raise ValueError(f"unknown candidates {sorted(unknown)}; allowed: {', '.join(PRE_ACQUISITION_ACTIONS)}")

    @property
    def mpm_arch(self) -> str:
        return "cuda" if self.arch == "gpu" else self.arch


@dataclass
class ItemResult:
    """Everything decided about one item (see :meth:`to_dict` for the JSON)."""

    item: FoodItem
    decision: Decision
    plans: dict[str, SkillPlan] = field(default_factory=dict)
    reports: dict[str, robots.ValidationReport] = field(default_factory=dict)
    outcomes: dict[str, SimOutcome] = field(default_factory=dict)
    outcome_items: dict[str, FoodItem] = field(default_factory=dict)


@dataclass
class PlateResult:
    """The plan for a whole plate."""

    config: LoopConfig
    predictor: str
    plate: Plate
    items: list[ItemResult]
    timings_s: dict[str, float]
    messages: list[str] = field(default_factory=list)
    camera: dict = field(default_factory=dict)  # which camera pose was used, and where it came from
    unknown_items: list[FoodItem] = field(default_factory=list)  # foods outside the ten classes, not planned

    def to_dict(self) -> dict:
        out_items = []
        for r in self.items:
            d = r.decision
            steps = []
            for s in d.steps:
                key = plan_key(s.skill, _after(d, s))
                plan = r.plans.get(key)
                rep = r.reports.get(key)
                steps.append({
                    "skill": s.skill, "purpose": s.purpose, "predicted_success": s.predicted_success,
                    "repeat_if_not_improved": s.repeat_if_not_improved,
                    "params": plan.params if plan else None,
                    "plan": plan.to_dict() if plan else None,
                    "validation": rep.to_dict() if rep else None,
                })
            out_items.append({
                "item": r.item.to_dict(),
                "predicted_success_before": dict(zip(ACQUISITION_ACTIONS, map(float, d.direct), strict=True)),
                "best_before": d.success_before,
                "best_after": d.success_after,
                "simulated": d.simulated,
                "steps": steps,
                "candidates": [{
                    "action": c.action,
                    "predicted_success": None if c.success is None else dict(zip(ACQUISITION_ACTIONS, map(float, c.success), strict=True)),
                    "best": None if c.success is None else c.best,
                    "sim_time_s": c.sim_time_s, "error": c.error} for c in d.candidates],
                "dropped": [{"skill": s, "reason": why} for s, why in d.dropped],
                "notes": list(d.notes),
            })
        return {"schema_version": PLAN_SCHEMA_VERSION, "type": "REPeatPlan", "robot": self.config.robot,
                "predictor": self.predictor, "threshold": self.config.threshold, "quality": self.config.quality,
                "arch": self.config.arch, "plate": self.plate.to_dict(), "camera": self.camera, "items": out_items,
                "unknown_items": [it.to_dict() for it in self.unknown_items],
                "timings_s": self.timings_s, "messages": self.messages}


def camera_record(observation) -> dict:
    """What plan.json says of the camera pose: the 4 x 4 T_plate_camera used, its source
    (``perception.PoseSource``) and, when it was estimated from the depth, how."""
    rec: dict = {"camera_pose": np.asarray(observation.camera_pose).round(6).tolist(),
                 "pose_source": observation.pose_source.value}
    est = observation.plate_frame
    if est is not None:
        rec.update(confidence=round(float(est.confidence), 3), method=est.method.value,
                   plate_outline_radius_m=round(float(est.radius_m), 4))
    return rec


def plan_key(skill: str, after: str | None) -> str:
    """The key of a skill's plan and report in :class:`ItemResult`: planned for the item as
    observed (``after`` None) or as the pre-acquisition ``after`` left it in simulation."""
    return skill if after is None else f"{skill}@after:{after}"


def chosen_plans(result: PlateResult) -> dict[str, SkillPlan]:
    """Every chosen step's plan, keyed ``item<k>/<skill>`` (k: the item's id), in plan order."""
    out: dict[str, SkillPlan] = {}
    for res in result.items:
        for step in res.decision.steps:
            plan = res.plans.get(plan_key(step.skill, _after(res.decision, step)))
            if plan is not None:
                out[f"item{res.item.item_id}/{step.skill}"] = plan
    return out


def neighbours_of(items: Sequence[FoodItem], index: int) -> tuple[FoodItem, ...]:
    """Every item of the plate but ``items[index]``."""
    return tuple(it for k, it in enumerate(items) if k != index)


def _after(d: Decision, step) -> str | None:
    if step.purpose is not SkillKind.ACQUISITION:
        return None
    pre = [s.skill for s in d.steps if s.purpose is SkillKind.PRE_ACQUISITION]
    return pre[0] if pre else None


class _Timer:
    def __init__(self) -> None:
        self.t: dict[str, float] = {}

    def add(self, stage: str, seconds: float) -> None:
        self.t[stage] = self.t.get(stage, 0.0) + seconds


def run_plate(observation, config: LoopConfig, plate: Plate | None = None,
              progress: Callable[[str], None] | None = None, recorder: Recorder | None = None) -> PlateResult:
    """The REPeat loop over every item of an observed plate.

    Args:
        observation: a perception.Observation (camera_pose in the plate frame).
        config: :class:`LoopConfig`.
        plate: the plate's size (radius, rim); default: the robot config's plate.
        progress: called with a short message at each stage (the CLI shows them).
        recorder: a :class:`repeat_feeding.recording.Recorder`: the observation, segmentation,
            items and every simulated candidate go into its recording (the caller logs the
            chosen plan and closes it).
    Returns:
        :class:`PlateResult`; an observation with no food gives no items (not an error).
    """
    import perception
    from perception.real2sim import real2sim
    from perception.spanet_soft import crop_item, make_predictor

    say = progress or (lambda msg: None)
    timer = _Timer()
    robot = robots.load(config.robot)
    plate = plate or Plate(robot.plate.radius_m, robot.plate.rim_height_m)
    placed = robot.plate  # where the plate sits for this robot: validation uses its pose

    t = time.perf_counter()
    say("segmenting the plate")
    if recorder is not None:
        recorder.observation(observation)
        recorder.plate_outline(plate.radius_m, plate.rim_height_m)
    instances = perception.segment(observation)
    timer.add("segment", time.perf_counter() - t)
    if not instances:
        return PlateResult(config, "none (no food found)", plate, [], timer.t, ["no food found on the plate"],
                           camera_record(observation))

    t = time.perf_counter()
    content = real2sim(observation, instances, plate=plate, make_particles=False)
    items = list(content.food_items)
    if recorder is not None:
        recorder.segmentation(instances, items, observation.depth.shape)
    crops = np.stack([crop_item(observation.rgb, inst.mask) for inst in instances])
    timer.add("real2sim_items", time.perf_counter() - t)
    # A food outside the ten classes has no skills' parameters, no success model and no
    # material: it is not planned, but it stays on the plate as a neighbour (a wall) of the others.
    known = [k for k, it in enumerate(items) if it.food_class != UNKNOWN_FOOD]
    messages = [f"item {k}: a food outside the ten classes (unknown; class confidence {instances[k].confidence:.2f}, "
                f"{it.volume_m3 * 1e6:.1f} cm3 at ({1e3 * it.xy[0]:.0f}, {1e3 * it.xy[1]:.0f}) mm): not planned; "
                "it counts as a neighbour of the others" for k, it in enumerate(items) if it.food_class == UNKNOWN_FOOD]
    for m in messages:
        say(m)

    t = time.perf_counter()
    predictor = make_predictor(config.checkpoint)
    direct = dict(zip(known, predictor.predict([items[k] for k in known], crops[known]), strict=True)) if known else {}
    timer.add("predict", time.perf_counter() - t)
    say(f"predicted {len(known)} items with {predictor.description}")

    full_content = None  # particles are reconstructed only if some item needs simulation
    results = []
    for i in known:
        item = items[i]
        res = ItemResult(item, Decision(direct[i], ()))

        def validate_skill(skill: str, after: str | None, _res=res, _item=item, _i=i) -> str | None:
            food = _res.outcome_items.get(after, _item) if after else _item
            t0 = time.perf_counter()
            # the plan simulated for a pre-acquisition (derived with the same neighbours)
            plan = _res.plans.get(plan_key(skill, None)) if after is None else None
            if plan is None:
                plan = plan_skill(skill, food, plate, neighbours_of(items, _i))
            rep = robots.validate(robot, plan, plate=placed)
            timer.add("validate", time.perf_counter() - t0)
            _res.plans[plan_key(skill, after)] = plan
            _res.reports[plan_key(skill, after)] = rep
            return None if rep.feasible else "; ".join(rep.reasons)

        def simulate(actions, _i=i, _res=res):
            nonlocal full_content
            if full_content is None:
                t0 = time.perf_counter()
                say("reconstructing particles (Real2Sim)")
                q = config.quality.settings
                full_content = real2sim(observation, instances, plate=plate, dx_m=q.dx_m,
                                        particles_per_cell=q.particles_per_cell, seed=config.seed)
                timer.add("real2sim_particles", time.perf_counter() - t0)
            return _simulate_item(observation, full_content, _i, actions, plate, config, predictor, _res, timer, say,
                                  recorder)

        res.decision = decide(direct[i], simulate, validate_skill, config.threshold, config.candidates)
        results.append(res)
    return PlateResult(config, predictor.description, plate, results, timer.t, messages, camera_record(observation),
                       [items[k] for k in range(len(items)) if k not in direct])


class ReobserveFailure(enum.StrEnum):
    """Why an item was not seen again."""

    NOT_SIMULATED = "not_simulated"  # the candidate's simulation gave no outcome to look at
    NO_FOOD = "no_food"  # segmentation found no food at all
    ITEM_NOT_FOUND = "item_not_found"  # no instance of the item's food near where it should be


@dataclass(frozen=True, eq=False)
class Reobservation:
    """An item looked for again in a new observation: found, or why not.

    Attributes:
        item: the best-predicted matching FoodItem (plate frame), or None when not found.
        success: (3,) predicted success of skills.ACQUISITION (skewer, scoop, twirl), or None.
        failure: why the item was not found; None when it was.
        detail: the reason in words ("" when found).
    """

    item: FoodItem | None
    success: np.ndarray | None
    failure: ReobserveFailure | None = None
    detail: str = ""

    def __post_init__(self) -> None:
        if (self.failure is None) != (self.item is not None and self.success is not None):
            raise ValueError("a Reobservation has an item and its success, or a failure, not both or neither")

    @classmethod
    def seen(cls, item: FoodItem, success: np.ndarray) -> Reobservation:
        """The item was found with this (3,) success."""
        return cls(item, np.asarray(success, dtype=float))

    @classmethod
    def lost(cls, failure: ReobserveFailure, detail: str) -> Reobservation:
        """The item was not found, for ``failure`` (``detail`` in words)."""
        return cls(None, None, ReobserveFailure(failure), detail)

    @property
    def found(self) -> bool:
        return self.failure is None


def reobserve(observation, food_class: str, near_xy: np.ndarray, plate: Plate, predictor, *,
              instances: list | None = None, is_item: np.ndarray | None = None) -> Reobservation:
    """Find an item again in a new observation (a rendered outcome, or the camera after the
    robot acted) and predict its success.

    Args:
        observation: the new perception.Observation.
        food_class: the item's food; only instances of it count (a neighbour torn by the same
            stroke is not the item, however acquirable it looks).
        near_xy: (2,) where the item should be, plate frame, m: instances within
            :data:`MATCH_RADIUS_M` count (a cut makes two pieces); or (M, 2 or 3) the item's
            simulated particles: instances within MATCH_RADIUS_M of their centroid, or within
            :data:`ON_ITEM_RADIUS_M` of any of them, count.
        plate: the plate; predictor: as for :func:`run_plate`.
        instances: the observation's food instances; None -> ``perception.segment`` of it (a
            simulated outcome passes those of its item map,
            :func:`perception.outcome.outcome_instances`).
        is_item: (len(instances),) bool, which instances are the item; None -> those of
            ``food_class`` near ``near_xy`` (above).
    Returns:
        :class:`Reobservation`: the best-predicted matching FoodItem and its (3,) success, or
        why none was found.
    """
    import perception
    from perception.real2sim import real2sim
    from perception.spanet_soft import crop_item

    inst = perception.segment(observation) if instances is None else list(instances)
    if is_item is not None and len(is_item) != len(inst):
        raise ValueError(f"is_item has {len(is_item)} entries for {len(inst)} instances")
    if not inst:
        return Reobservation.lost(ReobserveFailure.NO_FOOD, "no food found in the outcome")
    content = real2sim(observation, inst, plate=plate, make_particles=False)
    pts = np.atleast_2d(np.asarray(near_xy, dtype=float))[:, :2]
    centre = pts.mean(axis=0)

    def matches(it: FoodItem) -> bool:
        if it.food_class != food_class:
            return False
        if np.linalg.norm(it.xy - centre) < MATCH_RADIUS_M:
            return True
        return len(pts) > 1 and float(np.min(np.linalg.norm(pts - it.xy, axis=1))) < ON_ITEM_RADIUS_M

    if is_item is None:
        near = [k for k, it in enumerate(content.food_items) if matches(it)]
    else:
        near = [k for k in range(len(inst)) if is_item[k]]
    if not near:
        return Reobservation.lost(ReobserveFailure.ITEM_NOT_FOUND, "the item was not found again in the outcome")
    its = [content.food_items[k] for k in near]
    crops = np.stack([crop_item(observation.rgb, inst[k].mask) for k in near])
    p = predictor.predict(its, crops)
    best = int(np.argmax(p.max(axis=1)))
    return Reobservation.seen(its[best], p[best])


def _simulate_item(observation, content, index: int, actions, plate: Plate, config: LoopConfig, predictor,
                   res: ItemResult, timer: _Timer, say, recorder: Recorder | None = None) -> list[Candidate]:
    import perception
    from perception.classifiers import BITE_MIN_M3
    from perception.outcome import instance_volumes, outcome_instances
    from perception.sim2real import sim2real_camera

    item = content.items[index].item
    sim_items = [SimItem.from_content(c) for c in content.items]
    neighbours = neighbours_of(list(content.food_items), index)
    plans = {a: plan_skill(a, item, plate, neighbours) for a in actions}
    res.plans.update(plans)
    camera = sim2real_camera(observation)
    say(f"item {index} ({item.food_class}): simulating {len(plans)} candidates")
    t0 = time.perf_counter()
    # the observer only when recording: a stand-in simulate_candidates need not know it
    watch = {"observer": recorder.candidates_of(index)} if recorder is not None else {}
    outcomes = simulate_candidates(sim_items, plate, plans, camera, config.quality, config.mpm_arch, config.seed,
                                   **watch)
    timer.add("simulate", time.perf_counter() - t0)
    cands = []
    t0 = time.perf_counter()
    def look(o: SimOutcome) -> Reobservation:
        if o.error is not None:
            return Reobservation.lost(ReobserveFailure.NOT_SIMULATED, o.error)
        if o.positions_m is None or o.rgb is None or o.depth is None:
            return Reobservation.lost(ReobserveFailure.NOT_SIMULATED, "the simulation returned no particles or render")
        target = o.positions_m[o.item_slices[index]][:, :2]
        seen_obs = perception.Observation(o.rgb, o.depth, observation.K, observation.camera_pose, o.particle_spacing_m)
        if o.item_map is None:
            return reobserve(seen_obs, item.food_class, target, plate, predictor)
        xy = seen_obs.points_plate()[..., :2]
        on_plate = np.hypot(xy[..., 0], xy[..., 1]) <= plate.radius_m  # food flung off the plate is no item
        inst, owner = outcome_instances(o.item_map, [s.item.food_class for s in sim_items], on_plate)
        # a crumb is no bite: the simulated volume under an instance, not its splats' footprint
        vol = instance_volumes(inst, o.positions_m[o.item_slices[index]], float(sim_items[index].particle_volume_m3 or 0.0),
                               camera)
        return reobserve(seen_obs, item.food_class, target, plate, predictor, instances=inst,
                         is_item=(owner == index) & (vol >= BITE_MIN_M3))

    # OpenCV and numpy release the GIL: the outcomes are re-segmented side by side.
    with ThreadPoolExecutor(max_workers=max(1, min(len(outcomes), os.cpu_count() or 1))) as pool:
        seen_all = list(pool.map(look, outcomes))
    for o, seen in zip(outcomes, seen_all, strict=True):
        res.outcomes[o.action] = o
        if seen.item is None:  # not found (a Reobservation has an item and its success, or neither)
            cands.append(Candidate(o.action, None, o.sim_time_s, seen.detail))
            continue
        res.outcome_items[o.action] = seen.item
        cands.append(Candidate(o.action, seen.success, o.sim_time_s))
    timer.add("sim2real_repredict", time.perf_counter() - t0)
    if recorder is not None:
        recorder.outcomes(index, res.outcomes, tuple(cands), ACQUISITION_ACTIONS)
    return cands
