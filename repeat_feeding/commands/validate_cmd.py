"""``repeat-feeding validate``: kinematic validation of a trajectory or a skill on a robot."""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..cli import UsageError
from . import _record_args as record_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate", help="validate a SkillPlan or a skill on a robot in MuJoCo",
        description=(
            "Validate kinematically in MuJoCo: IK (mink) at every waypoint, time parameterization "
            "(ruckig), then dense checks of collisions, clearances, tip-path deviation in contact "
            "phases and joint limits. Exit code 0 = feasible, 1 = infeasible, 2 = bad input."),
        epilog=("examples:\n"
                "  repeat-feeding validate --robot kinova_gen3_7dof --skill scoop\n"
                "  repeat-feeding validate --robot franka_panda --skill cut --food 0.03,-0.02,45 --json\n"
                "  repeat-feeding validate --robot ur5 --trajectory plan.json\n"
                "  repeat-feeding validate --all --json\n"
                "  MUJOCO_GL=osmesa repeat-feeding validate --robot franka_panda --skill flip --render flip.mp4"),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", help="robot name (see `repeat-feeding robots`) or a config .toml path")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--trajectory", metavar="FILE", help="a SkillPlan JSON file")
    src.add_argument("--skill", help="a skill name: " + ", ".join(_skill_names()))
    src.add_argument("--all", action="store_true", help="every skill on every robot (or on --robot) at four placements; "
                     "a robot config that does not load is reported and skipped (exit 2 at the end)")
    p.add_argument("--food", metavar="X,Y,YAW", help="food placement in the plate frame: x m, y m, major axis deg (default 0,0,0)")
    p.add_argument("--food-class", help="food class for --skill (default: the skill's representative food)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--save-plan", metavar="FILE", help="write the skill's SkillPlan JSON here")
    p.add_argument("--render", metavar="OUT", help="render the execution: OUT.mp4 or a folder of PNG frames (needs MUJOCO_GL=egl|osmesa)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second of --render (default 30)")
    record_args.add(p, "the validated trajectory: the robot's links and the utensil moving along it, and the "
                       "plan's tip path (one case: not with --all)", default_rate_hz=30.0)
    p.set_defaults(func=run)


def _skill_names() -> list[str]:
    import skills

    return skills.available()


def _parse_food(text: str | None) -> tuple[float, float, float]:
    if text is None:
        return (0.0, 0.0, 0.0)
    try:
        x, y, yaw = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"--food {text!r}: expected X,Y,YAW (metres, metres, degrees), e.g. 0.03,-0.02,45") from None
    return x, y, yaw


def run(args: argparse.Namespace) -> int:
    import robots
    import skills
    from robots.validate import REQUIRED_CLEARANCE_M, clearance_text
    from robots.validation_cases import food_at, plan_skill, run_matrix

    if args.all and args.record:
        raise UsageError("--record records one validated case: give --skill or --trajectory, not --all")
    if args.all:
        broken: list[robots.ConfigFailure]
        if args.robot:
            bots, broken = [robots.load(args.robot)], []
        else:  # a broken config is reported and skipped; the others are still validated
            from .robots_cmd import report_broken

            bots, broken = robots.load_available()
            report_broken(broken, "validate")
        from tqdm import tqdm

        bar = tqdm(total=len(bots) * len(skills.available()) * 4, desc="validate", unit="case", file=sys.stderr,
                   disable=None)
        cases = run_matrix(bots, progress=lambda c: bar.update(1))
        bar.close()
        rows = [{"robot": c.robot, "skill": c.skill, "food": list(c.placement), "feasible": c.report.feasible,
                 "reasons": list(c.report.reasons), "duration_s": c.report.duration_s,
                 "clearance_margin_m": c.report.clearance_margin_m,
                 "validation_s": c.report.timings_s["total"]} for c in cases]
        n_ok = sum(r["feasible"] for r in rows)
        ok_margins = [r["clearance_margin_m"] for r in rows if r["feasible"]]
        least = min(ok_margins, default=float("nan"))
        if args.json:
            print(json.dumps({"cases": len(rows), "feasible": n_ok, "infeasible": len(rows) - n_ok,
                              "min_feasible_clearance_margin_m": least, "results": rows}, indent=2))
        else:
            for r in rows:
                mark = "ok " if r["feasible"] else "NO "
                why = "" if r["feasible"] else f"  <- {r['reasons'][0]}"
                margin = clearance_text(r["clearance_margin_m"] + REQUIRED_CLEARANCE_M, REQUIRED_CLEARANCE_M)
                print(f"{mark} {r['robot']:18s} {r['skill']:11s} food {tuple(r['food'])}  "
                      f"clearance margin {margin:>10s}{why}")
            print(f"{n_ok}/{len(rows)} feasible; smallest clearance margin of a feasible case "
                  f"{1e3 * least:.1f} mm (clearances are measured up to 20 mm)")
        if broken:
            print(f"{len(broken)} robot config(s) did not load and were skipped: "
                  + ", ".join(b.name for b in broken), file=sys.stderr)
            return 2
        return 0 if n_ok == len(rows) else 1

    if not args.robot:
        raise UsageError("--robot is required (or use --all); robots: " + ", ".join(robots.available()))
    robot = robots.load(args.robot)
    if args.trajectory:
        path = Path(args.trajectory)
        if not path.is_file():
            raise UsageError(f"--trajectory {path}: no such file")
        try:
            plan = skills.SkillPlan.from_json(path.read_text())
        except skills.PlanFormatError as e:
            raise UsageError(f"--trajectory {path}: {e}") from None
    elif args.skill:
        skills.get(args.skill)  # UnknownSkillError lists the names
        x, y, yaw = _parse_food(args.food)
        off = math.hypot(x, y)
        if off >= robot.plate.radius_m:
            raise UsageError(f"--food {args.food!r}: the food's centre is {off * 1000:.0f} mm from the plate centre, "
                             f"outside the plate (inner radius {robot.plate.radius_m * 1000:.0f} mm for {robot.name}); "
                             "X,Y are in the plate frame, metres")
        food = food_at(args.skill, x, y, yaw)
        if args.food_class:
            import dataclasses

            food = dataclasses.replace(food, food_class=args.food_class)
        plan = plan_skill(args.skill, food, robot.plate)
    else:
        raise UsageError("give --trajectory FILE, --skill NAME or --all")
    if args.save_plan:
        Path(args.save_plan).write_text(plan.to_json(indent=1))
    recorder = record_args.open_recorder(args)
    report = robots.validate(robot, plan)
    print(report.to_json() if args.json else report.summary())
    if recorder is not None:
        from ..recording import record_trajectory

        try:
            if report.trajectory is None:
                print("repeat-feeding validate: the recording holds no motion: validation produced no trajectory",
                      file=sys.stderr)
            else:
                n = record_trajectory(recorder, robot, report.trajectory, plan)
                print(f"recorded {n} frames to {recorder.options.path}", file=sys.stderr)
        finally:
            recorder.close()
    if args.render:
        from robots.render import RenderUnavailable, render_frames, write_video

        if report.trajectory is None:
            print("repeat-feeding validate: cannot render: validation produced no trajectory", file=sys.stderr)
            return 2
        try:
            frames = render_frames(robot, report.trajectory, fps=args.fps)
        except RenderUnavailable as e:
            print(f"repeat-feeding validate: cannot render: {e}", file=sys.stderr)
            return 2
        out = write_video(frames, args.render, fps=args.fps)
        print(f"rendered {len(frames)} frames to {out}", file=sys.stderr)
    return 0 if report.feasible else 1
