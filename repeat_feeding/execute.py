"""Executing a REPeat plan item by item: pre-acquisition, re-observe, the repeat-once rule,
then the bite acquisition planned for the item as it is now (paper, "REPeat" and "Evaluation
Procedure").

The world the plan runs in is anything with ``act(plan)`` and ``observe()``: the robot through
:mod:`hw_bridge` and a camera, or :class:`SimWorld`, which carries the reconstructed plate's
particles from one action to the next in the MPM engine (``repeat-feeding demo --execute``).
Bite acquisition itself is not simulated (REPeat predicts it from the image instead: its
Sim2Real gap is too large), so a SimWorld records acquisitions without physics.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

import robots
from robots.validation_cases import plan_skill
from skills import FoodItem, Plate, SkillKind, SkillPlan

from .decision import ACQUISITION_ACTIONS, after_execution
from .pipeline import PlateResult, plan_key, reobserve


class World(Protocol):
    """Where a plan is executed."""

    def act(self, plan: SkillPlan) -> None:
        """Execute one skill plan."""

    def observe(self):
        """A perception.Observation of the plate as it is now."""


@dataclass
class ItemExecution:
    """What happened to one item.

    Attributes:
        item_id: the item's id in the plan; food_class: its food.
        executed: skills in the order they ran (a repeated pre-acquisition appears twice).
        success_before: best predicted success before anything ran.
        reobserved: best predicted success re-observed after each pre-acquisition run.
        acquisition: the bite acquisition run last (None if none was feasible or the item was lost).
        acquisition_plan, report: its SkillPlan (for the item as re-observed) and validation.
        notes: why things happened.
    """

    item_id: int
    food_class: str
    executed: list[str] = field(default_factory=list)
    success_before: float = 0.0
    reobserved: list[float] = field(default_factory=list)
    acquisition: str | None = None
    acquisition_plan: SkillPlan | None = None
    report: robots.ValidationReport | None = None
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"item_id": self.item_id, "food_class": self.food_class, "executed": list(self.executed),
                "success_before": self.success_before, "reobserved": list(self.reobserved),
                "acquisition": self.acquisition,
                "acquisition_plan": self.acquisition_plan.to_dict() if self.acquisition_plan else None,
                "validation": self.report.to_dict() if self.report is not None else None,
                "notes": list(self.notes)}


def execute_plate(result: PlateResult, world: World, predictor=None) -> list[ItemExecution]:
    """Run every item's chosen skills in ``world``.

    For an item with a pre-acquisition: run it, re-observe and re-predict the item; if the best
    success has not improved over the direct prediction, run it once more (the paper's
    repeat-once rule); then plan the best acquisition for the item as re-observed, validate it
    on the robot (an infeasible one gives way to the next best) and run it.

    Args:
        result: the plan of :func:`repeat_feeding.pipeline.run_plate`.
        world: where to act and observe.
        predictor: the success predictor (default: the plan's, rebuilt from its config).
    """
    from perception.spanet_soft import make_predictor

    predictor = predictor or make_predictor(result.config.checkpoint)
    robot = robots.load(result.config.robot)
    plate = result.plate
    out = []
    for r in result.items:
        d = r.decision
        ex = ItemExecution(r.item.item_id if r.item.item_id is not None else len(out), r.item.food_class,
                           success_before=d.success_before)
        out.append(ex)
        pre = [s for s in d.steps if s.purpose is SkillKind.PRE_ACQUISITION]
        item, success = r.item, d.direct
        if pre:
            skill = pre[0].skill
            look = _RunAndLook(world, skill, r.plans[plan_key(skill, None)], ex, r.item.food_class,
                               r.outcome_items.get(skill, r.item).xy, plate, predictor)
            first = look()
            d, success, runs = after_execution(d, first, look.again)
            ex.notes.extend(n for n in d.notes if n not in r.decision.notes)
            if look.item is None:
                ex.notes.append("the item was lost: no acquisition")
                continue
            item = look.item
        _acquire(ex, item, np.asarray(success, float), plate, robot, world)
    return out


@dataclass(eq=False)
class _RunAndLook:
    """Run one item's pre-acquisition plan in ``world``, re-observe the item and predict its
    success; ``item`` is the item as last seen (None: lost)."""

    world: World
    skill: str
    plan: SkillPlan
    ex: ItemExecution
    food_class: str
    expected_xy: np.ndarray
    plate: Plate
    predictor: object
    item: FoodItem | None = None

    def __call__(self) -> np.ndarray:
        skill = self.skill
        self.world.act(self.plan)
        self.ex.executed.append(skill)
        seen = reobserve(self.world.observe(), self.food_class, self.expected_xy, self.plate, self.predictor)
        if seen.item is None or seen.success is None:  # not found (a Reobservation has both or neither)
            self.ex.notes.append(f"after {skill}: {seen.detail}")
            self.item = None
            self.ex.reobserved.append(0.0)
            return np.zeros(len(ACQUISITION_ACTIONS))
        self.item = seen.item
        self.ex.reobserved.append(float(np.max(seen.success)))
        return seen.success

    def again(self, _skill: str) -> np.ndarray:
        """after_execution's execute_again: the same plan once more."""
        return self()


def _acquire(ex: ItemExecution, item: FoodItem, success: np.ndarray, plate: Plate, robot, world: World) -> None:
    for i in np.argsort(-success, kind="stable"):
        skill = ACQUISITION_ACTIONS[int(i)]
        plan = plan_skill(skill, item, plate)
        rep = robots.validate(robot, plan, plate=robot.plate)
        if not rep.feasible:
            ex.notes.append(f"{skill} infeasible for the item as re-observed: {'; '.join(rep.reasons)}")
            continue
        world.act(plan)
        ex.executed.append(skill)
        ex.acquisition, ex.acquisition_plan, ex.report = skill, plan, rep
        return
    ex.notes.append("no feasible acquisition")


class SimWorld:
    """The plate as the MPM engine carries it from action to action (a digital twin).

    Args:
        observation: the observation the plan was made from (its camera renders the world).
        result: the plan (plate, quality, arch, seed).
    """

    def __init__(self, observation, result: PlateResult):
        import perception
        from perception.real2sim import real2sim

        from .simulate import SimItem

        cfg = result.config
        q = cfg.quality.settings
        inst = perception.segment(observation)
        content = real2sim(observation, inst, plate=result.plate, dx_m=q.dx_m,
                           particles_per_cell=q.particles_per_cell, seed=cfg.seed)
        self.items = [SimItem.from_content(c) for c in content.items]
        self.observation, self.plate, self.config = observation, result.plate, cfg
        self.log: list[str] = []

    def act(self, plan: SkillPlan) -> None:
        from .simulate import simulate_candidates

        if plan.skill in ACQUISITION_ACTIONS:
            self.log.append(f"{plan.skill}: recorded (bite acquisition is not simulated)")
            return
        (o,) = simulate_candidates(self.items, self.plate, {plan.skill: plan}, self._camera(), self.config.quality,
                                   self.config.mpm_arch, self.config.seed)
        if o.error is not None:
            raise RuntimeError(f"{plan.skill} could not be simulated: {o.error}")
        if o.positions_m is None:
            raise RuntimeError(f"{plan.skill}: the simulation returned no particle positions")
        self.items = [replace(s, positions_m=o.positions_m[sl]) for s, sl in zip(self.items, o.item_slices, strict=True)]
        self.log.append(f"{plan.skill}: simulated")

    def observe(self):
        import perception

        from .simulate import render_items

        pos = np.concatenate([s.positions_m for s in self.items])
        o = render_items(pos, self.items, self._camera(), self.plate)
        return perception.Observation(o.rgb, o.depth, self.observation.K, self.observation.camera_pose,
                                      o.particle_spacing_m)

    def _camera(self):
        from perception.sim2real import sim2real_camera

        return sim2real_camera(self.observation)
