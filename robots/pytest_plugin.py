"""pytest plugin for skill unit tests in MuJoCo (registered as the ``pytest11`` entry point
``repeat_feeding``, so it is active wherever repeat-feeding is installed).

Fixtures:
    robot: parametrized over every embodiment in ``robots.available()`` (a test that takes it runs
        once per robot), plus configs outside the package named by ``--robot-config PATH``
        (repeatable) or the environment variable ``REPEAT_FEEDING_ROBOT_CONFIGS`` (paths separated
        by ``os.pathsep``); such a robot's name is its file's stem. Restrict with
        ``@pytest.mark.robots("franka_panda", ...)``.
    validate_skill: ``validate_skill(robot, plan_or_skill, food=None) -> ValidationReport``;
        asserts feasibility and fails with a readable list of what broke (which waypoint or time,
        which joint or geom pair, the value, the limit and by how much).

Example::

    import skills

    def test_my_scoop(robot, validate_skill):
        food = skills.FoodItem("oatmeal", centroid_m=(0.02, 0.01, 0.0))
        plan = skills.Scoop.for_food(food, robot.plate).plan(food, robot.plate)
        validate_skill(robot, plan)
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

#: Environment variable naming robot config files outside the package (``os.pathsep``-separated).
CONFIGS_ENV = "REPEAT_FEEDING_ROBOT_CONFIGS"


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--robot-config", action="append", default=[], metavar="PATH",
                     help=f"a robot config .toml outside repeat-feeding for the `robot` fixture (repeatable; also ${CONFIGS_ENV})")


def _extra_configs(config: pytest.Config) -> dict[str, str]:
    """Name (the file's stem) -> path of every config given by option or environment."""
    paths = list(config.getoption("--robot-config") or []) + [p for p in os.environ.get(CONFIGS_ENV, "").split(os.pathsep) if p]
    return {Path(p).stem: str(Path(p)) for p in paths}


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "robots(*names): run the `robot` fixture only on these embodiments")


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "robot" not in metafunc.fixturenames:
        return
    import robots

    extra = _extra_configs(metafunc.config)
    names = robots.available() + [n for n in extra if n not in robots.available()]
    mark = metafunc.definition.get_closest_marker("robots")
    if mark is not None:
        unknown = [n for n in mark.args if n not in names]
        if unknown:
            # this test fails with the plain message; the rest of the file still runs
            msg = f"@pytest.mark.robots: unknown robot(s) {', '.join(map(repr, unknown))}; available: {', '.join(names)}"
            metafunc.parametrize("robot", [pytest.param(_UnknownRobots(msg), id="unknown-robot")], indirect=True)
            return
        names = [n for n in names if n in mark.args]
    metafunc.parametrize("robot", [pytest.param(extra.get(n, n), id=n) for n in names], indirect=True)


class _UnknownRobots:
    """The parameter of a test whose robots marker names robots that do not exist."""

    def __init__(self, message: str) -> None:
        self.message = message


@pytest.fixture
def robot(request: pytest.FixtureRequest):
    """One embodiment (a ``robots.Robot``)."""
    import robots

    if isinstance(request.param, _UnknownRobots):
        pytest.fail(request.param.message, pytrace=False)
    if str(request.param).endswith(".toml") and not Path(request.param).is_file():
        pytest.fail(f"robot config {request.param} (from --robot-config or ${CONFIGS_ENV}) does not exist", pytrace=False)
    return robots.load(request.param)


#: Groups of violations a failure message lists (the rest are counted).
MAX_GROUPS = 8


def format_failure(report) -> str:
    """The readable failure message of an infeasible report: the report's summary, then its
    violations grouped by kind and joint (how many, where, the worst one's value and limit)."""
    head = report.summary().splitlines()
    lines = [f"{report.skill} is not feasible on {report.robot}:",
             *(ln for ln in head[1:] if not ln.lstrip().startswith("- "))]
    groups: dict[tuple[str, str | None], list] = {}
    for v in report.violations:
        groups.setdefault((v.kind, v.joint), []).append(v)
    lines.append(f"  {len(report.violations)} violation(s) in {len(groups)} group(s):")
    for (kind, joint), vs in list(groups.items())[:MAX_GROUPS]:
        wps = [v.waypoint for v in vs if v.waypoint is not None]
        ts = [v.t_s for v in vs if v.t_s is not None]
        if wps:
            where = f"waypoint {wps[0]}" if len(wps) == 1 else f"waypoints {min(wps)}-{max(wps)}"
        elif ts:
            where = f"t={ts[0]:.2f} s" if len(ts) == 1 else f"t={min(ts):.2f}-{max(ts):.2f} s"
        else:
            where = "the plan"
        worst = max(vs, key=lambda v: v.excess if v.excess is not None else float("-inf"))
        extra = ""
        if worst.value is not None and worst.limit is not None and worst.excess is not None:
            extra = f" [worst: value {worst.value:.6g}, limit {worst.limit:.6g}, over by {worst.excess:.3g}]"
        count = f" ({len(vs)}x)" if len(vs) > 1 else ""
        jt = f" joint {joint}" if joint else ""
        lines.append(f"  - {kind}{jt} at {where}{count}: {worst.message}{extra}")
    if len(groups) > MAX_GROUPS:
        rest = sum(len(vs) for vs in list(groups.values())[MAX_GROUPS:])
        lines.append(f"  ... and {len(groups) - MAX_GROUPS} more group(s), {rest} violation(s)")
    return "\n".join(lines)


@pytest.fixture
def validate_skill():
    """Validate a plan (or a skill name / Skill with a food item) and assert it is feasible."""
    import robots as _robots
    import skills as _skills

    def check(robot, plan_or_skill, food=None, **kwargs):
        plan = plan_or_skill
        if not isinstance(plan, _skills.SkillPlan):
            if food is None:
                raise TypeError("validate_skill: give a SkillPlan, or a skill (name or instance) and a food item")
            if isinstance(plan, str):
                skill = _skills.get(plan).for_food(food, robot.plate)
            elif isinstance(plan, type):
                skill = plan.for_food(food, robot.plate)
            else:
                skill = plan
            plan = skill.plan(food, robot.plate)
        report = _robots.validate(robot, plan, **kwargs)
        if not report.feasible:
            pytest.fail(format_failure(report), pytrace=False)
        return report

    return check
