"""Benchmark: plan + validate every skill (skills.available()) on the 3 paper robots.

    python -m robots.bench_skills [--json]

It lives in robots, not skills: skills imports nothing of ours, and validating needs a robot.

Target (issue 3): <= 10 s in total after warm-up on a 2-core CPU.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

PAPER_ROBOTS = ("franka_panda", "kinova_gen3_7dof", "kinova_gen3_6dof")


def run() -> dict:
    import robots
    import skills
    from robots.validation_cases import food_at, plan_skill

    bots = [robots.load(n) for n in PAPER_ROBOTS]
    food = {s: food_at(s, 0.02, -0.01, 30.0) for s in skills.available()}
    for r in bots:  # warm-up
        robots.validate(r, plan_skill("skewer", food["skewer"], r.plate))
    table: dict = {}
    t_all = time.perf_counter()
    for r in bots:
        for s in skills.available():
            t0 = time.perf_counter()
            plan = plan_skill(s, food[s], r.plate)
            t1 = time.perf_counter()
            rep = robots.validate(r, plan)
            t2 = time.perf_counter()
            table[f"{r.name}/{s}"] = {"plan_s": t1 - t0, "validate_s": t2 - t1, "waypoints": plan.n,
                                      "feasible": rep.feasible}
    total = time.perf_counter() - t_all
    return {"machine": f"{platform.machine()} {os.cpu_count()} cores", "total_s": total, "cases": table,
            "all_feasible": all(v["feasible"] for v in table.values())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m robots.bench_skills", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    res = run()
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    import skills

    print(f"robots.bench_skills on {res['machine']}: plan + validate, {len(skills.available())} skills x 3 robots (target <= 10 s)")
    print(f"{'skill':12s}" + "".join(f"{r:>18s}" for r in PAPER_ROBOTS))
    for s in skills.available():
        print(f"{s:12s}" + "".join(f"{res['cases'][f'{r}/{s}']['plan_s'] + res['cases'][f'{r}/{s}']['validate_s']:17.3f}s"
                                    for r in PAPER_ROBOTS))
    print(f"total {res['total_s']:.2f} s, all feasible: {res['all_feasible']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
