"""The `repeat-feeding robots` and `validate` commands: output, JSON and exit codes."""
import json

import numpy as np

import skills
from repeat_feeding.cli import main


def test_robots_lists_all(capsys):
    assert main(["robots", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {"franka_panda", "kinova_gen3_7dof", "kinova_gen3_6dof"} <= {r["name"] for r in rows}


def test_validate_skill_feasible_exit_0(capsys):
    assert main(["validate", "--robot", "kinova_gen3_7dof", "--skill", "scoop", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["feasible"] is True and rep["skill"] == "scoop" and rep["robot"] == "kinova_gen3_7dof"
    for key in ("ik_pos_err_m", "tip_deviation_m", "min_clearance_m", "joint_limit_margin", "peak_qd",
                "peak_qdd", "peak_qddd", "duration_s"):
        assert key in rep


def test_validate_food_placement(capsys):
    assert main(["validate", "--robot", "franka_panda", "--skill", "cut", "--food", "0.03,-0.02,45"]) == 0
    assert "FEASIBLE" in capsys.readouterr().out


def test_validate_trajectory_file_infeasible_exit_1(tmp_path, capsys):
    food = skills.FoodItem("tofu", (0.0, 0.0, 0.0))
    plan = skills.Skewer.for_food(food, skills.Plate()).plan(food, skills.Plate())
    far = skills.SkillPlan("far", tuple(skills.Phase(p.name, p.t_s, p.tip_pos_m + [2.0, 0, 0], p.tip_quat, p.pitch_rad,
                                                     p.roll_rad, p.limit_force_n, p.end_force_n, p.contact)
                                        for p in plan.phases))
    f = tmp_path / "plan.json"
    f.write_text(far.to_json())
    assert main(["validate", "--robot", "kinova_gen3_6dof", "--trajectory", str(f)]) == 1
    assert "unreachable" in capsys.readouterr().out


def test_validate_bad_inputs_exit_2(tmp_path, capsys):
    assert main(["validate", "--robot", "nao", "--skill", "scoop"]) == 2
    assert "available" in capsys.readouterr().err
    assert main(["validate", "--robot", "ur5", "--skill", "stab"]) == 2
    assert main(["validate", "--robot", "ur5", "--skill", "scoop", "--food", "1,2"]) == 2
    # A food outside the plate is refused with the plate's radius (it used to validate, or list
    # IK failures without saying why).
    for outside in ("0.16,0,0", "0.5,0,0"):
        capsys.readouterr()
        assert main(["validate", "--robot", "kinova_gen3_7dof", "--skill", "scoop", "--food", outside]) == 2
        assert "outside the plate (inner radius 110 mm" in capsys.readouterr().err
    assert main(["validate", "--robot", "ur5", "--trajectory", str(tmp_path / "missing.json")]) == 2
    bad = tmp_path / "bad.json"
    bad.write_text('{"type": "SkillPlan", "schema_version": 1, "skill": "x", "phases": [{"name": "a", "t_s": [0, 0],'
                   ' "tip_pos_m": [[0,0,0],[0,0,0]], "tip_quat": [[1,0,0,0],[1,0,0,0]], "pitch_rad": [0,0],'
                   ' "roll_rad": [0,0], "limit_force_n": 5}]}')
    assert main(["validate", "--robot", "ur5", "--trajectory", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "index 1" in err


def test_save_plan_round_trips(tmp_path):
    out = tmp_path / "p.json"
    assert main(["validate", "--robot", "ur5", "--skill", "push_neg_y", "--save-plan", str(out)]) == 0
    plan = skills.SkillPlan.from_json(out.read_text())
    assert plan.skill == "push_neg_y" and np.isfinite(plan.duration_s)


def test_a_clearance_at_the_checks_cap_reads_as_a_bound(capsys):
    from robots.validate import CLEARANCE_MARGIN_M, clearance_text

    assert clearance_text(CLEARANCE_MARGIN_M) == ">= 20.0 mm"
    assert clearance_text(0.0123) == "12.3 mm"
    assert main(["validate", "--robot", "kinova_gen3_7dof", "--skill", "scoop"]) == 0
    out = capsys.readouterr().out
    assert "min clearance" in out and "table >= 20.0 mm" in out  # the scoop never comes near the table


def test_validate_all_into_a_closed_pipe_ends_quietly():
    """`repeat-feeding validate --all | head -2`: no BrokenPipeError traceback, exit 0."""
    import subprocess
    import sys

    p = subprocess.run(f"{sys.executable} -m repeat_feeding validate --all | head -2", shell=True,
                       capture_output=True, text=True, timeout=300)
    assert len(p.stdout.splitlines()) == 2
    assert "Traceback" not in p.stderr and "BrokenPipeError" not in p.stderr, p.stderr


def test_a_broken_config_is_reported_and_skipped_by_the_listing_and_validate_all(tmp_path, capsys, monkeypatch):
    import robots.robot
    from robots.config import config_paths

    broken = tmp_path / "broken_arm.toml"
    broken.write_text('name = "broken_arm"\n[model]\nsource = "mjcf"\n')  # no arm, no model file
    shipped = config_paths()
    monkeypatch.setattr(robots.robot, "config_paths", lambda: {"broken_arm": broken, "franka_panda": shipped["franka_panda"]})
    assert main(["robots", "--json"]) == 2
    out = capsys.readouterr()
    assert [r["name"] for r in json.loads(out.out)] == ["franka_panda"]
    assert "skipped robot 'broken_arm'" in out.err and str(broken) in out.err
    assert main(["validate", "--all", "--json"]) == 2
    out = capsys.readouterr()
    res = json.loads(out.out)
    assert {r["robot"] for r in res["results"]} == {"franka_panda"} and res["cases"] > 0
    assert "skipped robot 'broken_arm'" in out.err and "1 robot config(s) did not load" in out.err
