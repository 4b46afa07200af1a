"""Benchmark: IK time per waypoint and validation time of a 200-waypoint trajectory per robot.

    python -m robots.bench [--json] [--repeats N]

Target (issue 2): validating a 200-waypoint trajectory <= 0.5 s after warm-up on a 2-core CPU.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

import robots
import skills
from skills.build import Key, PhaseBuilder
from skills.geometry import tine_frame


def bench_plan(n_waypoints: int = 200) -> skills.SkillPlan:
    """A skill-like plan of exactly ``n_waypoints``: approach, a 6 cm square traced at plate
    height (contact phase, evenly spaced samples), retreat."""
    F = tine_frame([0, 0, -1], [0, 1, 0])
    q = skills.geometry.tip_quat(F, 0.0, 0.0)
    b = PhaseBuilder(Key(np.array([-0.03, -0.03, 0.06]), F))
    b.move("approach", [Key(np.array([-0.03, -0.03, 0.004]), F)], 0.05, 20.0)
    approach = b.phases[0]
    n_retreat = 12
    n = n_waypoints - approach.n - n_retreat
    corners = np.array([(-0.03, -0.03), (0.03, -0.03), (0.03, 0.03), (-0.03, 0.03), (-0.03, -0.03)])
    s = np.linspace(0, 4, n + 1)[1:]
    k = np.minimum(s.astype(int), 3)
    xy = corners[k] + (s - k)[:, None] * (corners[k + 1] - corners[k])
    t0 = approach.t_s[-1] + 0.02
    t = t0 + s * 0.06 / 0.03  # 3 cm/s along the square
    contact = skills.Phase("contact", t, np.column_stack([xy, np.full(n, 0.004)]), np.tile(q, (n, 1)),
                           np.zeros(n), np.zeros(n), limit_force_n=20.0, contact=True)
    zr = np.linspace(0.004, 0.06, n_retreat + 1)[1:]
    retreat = skills.Phase("retreat", t[-1] + 0.02 + np.arange(1, n_retreat + 1) * 0.1,
                           np.column_stack([np.full(n_retreat, -0.03), np.full(n_retreat, -0.03), zr]),
                           np.tile(q, (n_retreat, 1)), np.zeros(n_retreat), np.zeros(n_retreat), limit_force_n=20.0)
    return skills.SkillPlan("bench_square", (approach, contact, retreat))


def run(repeats: int = 3) -> dict:
    plan = bench_plan()
    per_robot: dict[str, dict] = {}
    out = {"machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.processor() or platform.platform()}",
           "waypoints": plan.n, "robots": per_robot}
    for name in robots.available():
        r = robots.load(name)
        robots.validate(r, plan)  # warm-up: builds the validator, compiles nothing else
        times, ik = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            rep = robots.validate(r, plan)
            times.append(time.perf_counter() - t0)
            ik.append(rep.timings_s["ik"] / plan.n)
        per_robot[name] = {
            "feasible": rep.feasible,
            "ik_ms_per_waypoint": 1e3 * float(np.median(ik)),
            "ik_iterations_per_waypoint": float(np.mean(rep.ik_iterations[1:])),
            "validate_200_s": float(np.median(times)),
            "stages_s": {k: round(v, 4) for k, v in rep.timings_s.items()},
        }
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m robots.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    res = run(a.repeats)
    if a.json:
        print(json.dumps(res, indent=2))
        return 0
    print(f"robots.bench on {res['machine']}: validating a {res['waypoints']}-waypoint trajectory (target <= 0.5 s)")
    print(f"{'robot':18s} {'IK ms/wp':>9s} {'iters/wp':>9s} {'validate s':>11s}  feasible")
    for n, v in res["robots"].items():
        print(f"{n:18s} {v['ik_ms_per_waypoint']:9.3f} {v['ik_iterations_per_waypoint']:9.2f} {v['validate_200_s']:11.3f}  {v['feasible']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
