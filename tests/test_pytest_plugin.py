"""The pytest plugin a skill test in an outside project uses (robots.pytest_plugin): an unknown
robot in the marker fails that test only, and an infeasible plan's failure is short and grouped."""

pytest_plugins = ["pytester"]


def test_an_unknown_robot_in_the_marker_fails_that_test_and_the_rest_still_run(pytester):
    pytester.makepyfile(test_outside="""
        import pytest

        @pytest.mark.robots("jaco_9000")
        def test_typo(robot):
            assert robot.name == "jaco_9000"

        @pytest.mark.robots("franka_panda")
        def test_fine(robot):
            assert robot.name == "franka_panda"
    """)
    res = pytester.runpytest("-p", "no:cacheprovider")
    res.assert_outcomes(passed=1, errors=1)  # a failure in the fixture: that test errors at setup
    out = res.stdout.str()
    assert "unknown robot(s) 'jaco_9000'; available: " in out and "franka_panda" in out
    assert "Traceback" not in out and "pluggy/_" not in out  # no pluggy traceback frames


def test_an_infeasible_plan_fails_with_its_summary_and_grouped_violations(pytester):
    pytester.makepyfile(test_outside="""
        import pytest
        import skills

        @pytest.mark.robots("franka_panda")
        def test_far_away(robot, validate_skill):
            food = skills.FoodItem("oatmeal", centroid_m=(0.0, 0.0, 0.0))
            plan = skills.get("scoop").for_food(food, robot.plate).plan(food, robot.plate)
            far = skills.SkillPlan.from_dict({**plan.to_dict()})
            d = far.to_dict()
            for ph in d["phases"]:
                ph["tip_pos_m"] = [[x + 1.5, y, z] for x, y, z in ph["tip_pos_m"]]  # 1.5 m out of reach
            validate_skill(robot, skills.SkillPlan.from_dict(d))
    """)
    res = pytester.runpytest("-p", "no:cacheprovider")
    res.assert_outcomes(failed=1)
    out = res.stdout.str()
    assert "scoop is not feasible on franka_panda:" in out and "IK residual max" in out
    assert "violation(s) in" in out and "ValidationReport(" not in out
    listed = [ln for ln in out.splitlines() if ln.strip().startswith("- ")]
    assert 1 <= len(listed) <= 8  # grouped, not one line per waypoint
    assert any("x)" in ln for ln in listed)  # a group says how many it holds


def test_a_config_outside_the_package_joins_the_robot_fixture(pytester, monkeypatch):
    from pathlib import Path

    import robots

    # the UR5's config under another name, outside the package (its model comes from
    # example-robot-data, so the copy loads from anywhere)
    src = Path(robots.__file__).parent / "configs" / "ur5.toml"
    mine = pytester.path / "my_arm.toml"
    mine.write_text(src.read_text().replace('name = "ur5"', 'name = "my_arm"'))
    pytester.makepyfile(test_outside="""
        import pytest

        @pytest.mark.robots("my_arm", "franka_panda")
        def test_names(robot):
            assert robot.name in ("my_arm", "franka_panda")
    """)
    res = pytester.runpytest("-p", "no:cacheprovider", "-v", "--robot-config", str(mine))
    res.assert_outcomes(passed=2)
    assert "test_names[my_arm]" in res.stdout.str()
    monkeypatch.setenv("REPEAT_FEEDING_ROBOT_CONFIGS", str(mine))
    res = pytester.runpytest("-p", "no:cacheprovider", "-v")
    res.assert_outcomes(passed=2)
    monkeypatch.setenv("REPEAT_FEEDING_ROBOT_CONFIGS", str(pytester.path / "nowhere.toml"))
    pytester.makepyfile(test_outside="""
        import pytest

        @pytest.mark.robots("nowhere")
        def test_missing(robot):
            assert robot.name == "nowhere"
    """)
    res = pytester.runpytest("-p", "no:cacheprovider")
    res.assert_outcomes(errors=1)
    assert "does not exist" in res.stdout.str()
