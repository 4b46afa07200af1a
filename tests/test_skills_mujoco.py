"""Every skill on every embodiment, at several food placements, validated in MuJoCo through the
project's own pytest plugin (the ``robot`` and ``validate_skill`` fixtures).

Known infeasible cases are listed here explicitly with the reason validation gives; they are
tested to stay infeasible for that reason, not skipped.
"""
import pytest

import robots
import skills
from robots.validation_cases import PLACEMENTS, food_at

#: No feasible case may sit this close to the validator's clearance limit: a MuJoCo or NumPy
#: patch release that moves contact distances by a fraction of a millimetre must not flip it.
MIN_FEASIBLE_MARGIN_M = 1e-3

# (robot, skill, placement index) -> a phrase the report's reasons must contain.
KNOWN_INFEASIBLE: dict[tuple[str, str, int], str] = {}


@pytest.mark.parametrize("skill", skills.available())
@pytest.mark.parametrize("placement", range(len(PLACEMENTS)))
def test_skill_is_feasible(robot, skill, placement, validate_skill):
    food = food_at(skill, *PLACEMENTS[placement])
    key = (robot.name, skill, placement)
    if key in KNOWN_INFEASIBLE:
        plan = skills.get(skill).for_food(food, robot.plate).plan(food, robot.plate)
        rep = robots.validate(robot, plan)
        assert not rep.feasible
        assert any(KNOWN_INFEASIBLE[key] in r for r in rep.reasons), rep.reasons
        return
    rep = validate_skill(robot, skill, food)
    assert rep.clearance_margin_m >= MIN_FEASIBLE_MARGIN_M, rep.summary()
    assert rep.tip_deviation_m <= 2e-3
    assert all(abs(v) <= 1.5708 for v in (rep.trajectory.q[:, -2].min(), rep.trajectory.q[:, -2].max()))

