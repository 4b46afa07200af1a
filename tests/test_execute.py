"""Executing a REPeat plan: the repeat-once rule in a closed loop (scripted world), and the MPM
world carrying the plate from one action to the next."""
import numpy as np
import pytest

import skills
from repeat_feeding import execute
from repeat_feeding.decision import Decision, Step
from repeat_feeding.pipeline import ItemResult, LoopConfig, PlateResult, Reobservation, ReobserveFailure

PLATE = skills.Plate(0.11, 0.02)
BANANA = skills.FoodItem("banana", (0.03, 0.02, 0.0), 0.3, (0.025, 0.012), 0.025, 5e-6, "isolated", True,
                         resting="on_side", item_id=0)
FLAT = skills.FoodItem("banana", (0.035, 0.02, 0.0), 0.3, (0.025, 0.024), 0.012, 5e-6, "isolated", True,
                       resting="flat", item_id=0)


class ScriptedWorld:
    def __init__(self):
        self.acted = []

    def act(self, plan):
        self.acted.append(plan.skill)

    def observe(self):
        return object()


def _plan_result(pre="flip"):
    direct = np.array([0.30, 0.25, 0.02])
    steps = (Step(pre, "pre_acquisition", 0.8, repeat_if_not_improved=True), Step("skewer", "acquisition", 0.8))
    r = ItemResult(BANANA, Decision(direct, steps, simulated=True))
    r.plans[pre] = skills.get(pre).for_food(BANANA, PLATE).plan(BANANA, PLATE)
    r.outcome_items[pre] = FLAT
    return PlateResult(LoopConfig(robot="kinova_gen3_7dof", arch="cpu"), "scripted", PLATE, [r], {})


def _script(monkeypatch, answers):
    calls = iter(answers)

    def fake_reobserve(observation, food_class, near_xy, plate, predictor):
        assert food_class == "banana" and np.allclose(near_xy, FLAT.xy)  # looked where the simulation put it
        return next(calls)

    monkeypatch.setattr(execute, "reobserve", fake_reobserve)


def test_improved_after_the_first_run_no_repeat_and_acquire_the_item_as_seen(monkeypatch):
    _script(monkeypatch, [Reobservation.seen(FLAT, np.array([0.8, 0.4, 0.02]))])
    world = ScriptedWorld()
    (ex,) = execute.execute_plate(_plan_result(), world, predictor=object())
    assert world.acted == ["flip", "skewer"] and ex.executed == ["flip", "skewer"]
    assert ex.reobserved == [0.8] and ex.acquisition == "skewer" and ex.report.feasible
    # the skewer was planned for the flat slice where it is now, not for the slice on its side
    assert ex.acquisition_plan.food["resting"] == "flat"
    assert np.allclose(ex.acquisition_plan.food["centroid_m"][:2], FLAT.xy)


def test_not_improved_repeats_the_pre_acquisition_exactly_once(monkeypatch):
    still_on_side = Reobservation.seen(BANANA, np.array([0.3, 0.25, 0.02]))
    _script(monkeypatch, [still_on_side, Reobservation.seen(FLAT, np.array([0.8, 0.4, 0.02]))])
    world = ScriptedWorld()
    (ex,) = execute.execute_plate(_plan_result(), world, predictor=object())
    assert world.acted == ["flip", "flip", "skewer"]
    assert ex.reobserved == [0.3, 0.8] and any("repeated once" in n for n in ex.notes)


def test_still_not_improved_after_the_repeat_acquires_the_best_anyway(monkeypatch):
    still = Reobservation.seen(BANANA, np.array([0.3, 0.25, 0.02]))
    _script(monkeypatch, [still, still])
    world = ScriptedWorld()
    (ex,) = execute.execute_plate(_plan_result(), world, predictor=object())
    assert world.acted == ["flip", "flip", "skewer"]  # twice, never three times


def test_an_item_lost_by_the_pre_acquisition_is_not_acquired(monkeypatch):
    _script(monkeypatch, [Reobservation.lost(ReobserveFailure.ITEM_NOT_FOUND, "the item was not found again")] * 2)
    world = ScriptedWorld()
    (ex,) = execute.execute_plate(_plan_result(), world, predictor=object())
    assert world.acted == ["flip", "flip"] and ex.acquisition is None
    assert any("lost" in n for n in ex.notes)
    assert "after flip: the item was not found again" in ex.notes


def test_a_reobservation_is_found_or_lost_never_both():
    assert Reobservation.seen(FLAT, [0.8, 0.4, 0.02]).found
    lost = Reobservation.lost("no_food", "no food found in the outcome")
    assert not lost.found and lost.failure is ReobserveFailure.NO_FOOD and lost.item is None
    with pytest.raises(ValueError, match="not both or neither"):
        Reobservation(FLAT, None)
    with pytest.raises(ValueError, match="not both or neither"):
        Reobservation(FLAT, np.zeros(3), ReobserveFailure.NO_FOOD, "no food")


@pytest.mark.slow
def test_sim_world_carries_the_plate_from_one_action_to_the_next():
    """SimWorld: a push moves the reconstructed item in MPM, and the next observation shows it."""
    import perception
    from perception.spanet_soft import make_predictor
    from repeat_feeding.pipeline import reobserve

    obs, _ = perception.synthetic.load_plate("plate_02")
    res = PlateResult(LoopConfig(arch="cpu"), "prior", PLATE, [], {})
    world = execute.SimWorld(obs, res)
    target = min(world.items, key=lambda s: s.item.volume_m3)
    before = target.positions_m.mean(axis=0)
    push = "push_pos_x" if before[0] > 0 else "push_neg_x"  # toward the nearer rim
    world.act(skills.get(push).for_food(target.item, PLATE).plan(target.item, PLATE))
    moved = next(s for s in world.items if s.item.item_id == target.item.item_id).positions_m.mean(axis=0)
    assert abs(moved[0] - before[0]) > 0.003  # pushed along x
    seen = reobserve(world.observe(), target.item.food_class, moved[:2], PLATE, make_predictor(None))
    assert seen.found, seen.detail
    assert np.linalg.norm(seen.item.xy - moved[:2]) < 0.01  # the camera sees it where the physics put it
    assert seen.item.environment == "wall"  # against the rim now
    world.act(skills.get("scoop").for_food(seen.item, PLATE).plan(seen.item, PLATE))
    assert world.log[-1].startswith("scoop: recorded")
