"""Benchmark: the whole REPeat decision for a medium plate, stage by stage.

    python -m repeat_feeding.bench [--plate plate_08] [--quality fast] [--arch cpu] [--json]

Target (issue 7): <= 60 s at ``--quality fast`` on a 2-core CPU for a medium plate (three
items, all six candidates simulated for the item that needs them: plate_08's tofu); <= 10 s at
``--quality full`` where a CUDA GPU is present.

The run is done twice in one process: the first pays Taichi's kernel front-end and loads (or,
on a fresh machine, compiles) the kernels; the second is what every later decision costs. Both
are reported.

    python -m repeat_feeding.bench --sim2real [--quality fast] [--plates plate_01 ...] [--json]

Sim2Real fidelity instead: each fixed plate is perceived, rebuilt as particles at the quality's
resolution, rendered back unchanged, and the render is scored by perception.bench's metrics
against the plate's ground truth (mask IoU, centroid, volume, environment, bite size, class).
No simulation runs: what it measures is what the loop loses between a plate and its picture
before any action moves the food.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from typing import TypedDict

import numpy as np

from .quality import Quality

#: Wall-time target of one plate per quality, s.
TARGET_S: dict[Quality, float] = {Quality.FAST: 60.0, Quality.FULL: 10.0}


class BenchRun(TypedDict):
    """One timed decision of :func:`run`."""

    run: str
    wall_s: float
    stages_s: dict[str, float]
    items: list[dict]


def run(plate: str = "plate_08", quality: Quality | str = Quality.FAST, arch: str = "cpu") -> dict:
    import perception

    from .pipeline import LoopConfig, run_plate

    quality = Quality(quality)
    obs, _ = perception.synthetic.load_plate(plate)
    cfg = LoopConfig(quality=quality, arch=arch)
    runs: list[BenchRun] = []
    for label in ("first (loads kernels)", "warm"):
        t0 = time.perf_counter()
        res = run_plate(obs, cfg)
        wall = time.perf_counter() - t0
        items = [{
            "food": r.item.food_class,
            "best_before": round(r.decision.success_before, 3),
            "best_after": round(r.decision.success_after, 3),
            "simulated": r.decision.simulated,
            "steps": [s.skill for s in r.decision.steps],
            "candidates": {c.action: {"best": round(c.best, 3), "sim_time_s": round(c.sim_time_s, 2),
                                      "error": c.error} for c in r.decision.candidates},
        } for r in res.items]
        runs.append({"run": label, "wall_s": round(wall, 2),
                     "stages_s": {k: round(v, 2) for k, v in res.timings_s.items()}, "items": items})
    from mpm import runtime

    rt = runtime.current()
    return {
        "plate": plate, "quality": quality, "arch": rt.arch if rt else arch,
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, {platform.processor() or platform.platform()}",
        "target_s": TARGET_S[quality], "runs": runs,
        "met": runs[-1]["wall_s"] <= TARGET_S[quality],
    }


def sim2real_round_trip(plates: list[str], quality: Quality | str = Quality.FAST) -> dict:
    """perception.bench metrics of each plate's unchanged Sim2Real render at ``quality``."""
    import perception
    from perception.bench import evaluate, summarize
    from perception.real2sim import real2sim
    from perception.sim2real import sim2real_camera

    from .simulate import SimItem, render_items

    q = Quality(quality).settings
    out = []
    for name in plates:
        obs, gt = perception.synthetic.load_plate(name)
        content = real2sim(obs, perception.segment(obs), plate=gt.plate, dx_m=q.dx_m,
                           particles_per_cell=q.particles_per_cell)
        items = [SimItem.from_content(c) for c in content.items]
        sim = render_items(np.concatenate([s.positions_m for s in items]), items, sim2real_camera(obs), gt.plate)
        out.append(evaluate(sim, gt, name=name, particles=False))
    return {"quality": quality, "summary": summarize(out), "plates": out}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m repeat_feeding.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plate", default="plate_08", help="synthetic plate (default plate_08: three items, one simulated)")
    ap.add_argument("--quality", choices=[q.value for q in Quality], default=Quality.FAST.value)
    ap.add_argument("--arch", choices=("auto", "cpu", "gpu"), default="cpu")
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--sim2real", action="store_true",
                    help="measure Sim2Real fidelity (unchanged round trip of the fixed plates) instead")
    ap.add_argument("--plates", nargs="*", default=None, metavar="NAME",
                    help="with --sim2real: plate names (default: all fifteen)")
    args = ap.parse_args(argv)
    import contextlib

    with contextlib.redirect_stdout(sys.stderr):  # Taichi's banner: keep stdout for the result
        from mpm.errors import ArchError

    if args.sim2real:
        from perception.bench import table
        from perception.synthetic import PLATE_NAMES

        with contextlib.redirect_stdout(sys.stderr):  # Taichi's banner
            res = sim2real_round_trip(args.plates or list(PLATE_NAMES), args.quality)
        if args.json:
            print(json.dumps(res, indent=1))
        else:
            print(f"Sim2Real round trip at --quality {args.quality} (rendered plate scored against its ground truth)")
            print(table(res["summary"]))
        return 0

    try:
        with contextlib.redirect_stdout(sys.stderr):  # Taichi's start-up lines
            out = run(args.plate, args.quality, args.arch)
    except ArchError as e:
        print(f"python -m repeat_feeding.bench: {e} (use --arch auto or --arch cpu)", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"REPeat decision on {out['plate']} at --quality {out['quality']} ({out['arch']}; {out['machine']})")
    for r in out["runs"]:
        stages = ", ".join(f"{k} {v:.1f} s" for k, v in r["stages_s"].items())
        print(f"  {r['run']}: {r['wall_s']:.1f} s  ({stages})")
    for it in out["runs"][-1]["items"]:
        line = f"  {it['food']}: {it['best_before']:.2f} -> {it['best_after']:.2f}  {' + '.join(it['steps'])}"
        if it["simulated"]:
            line += "  [" + ", ".join(f"{a} {c['best']:.2f} ({c['sim_time_s']:.1f} s)" for a, c in it["candidates"].items()) + "]"
        print(line)
    print(f"target {out['target_s']:.0f} s: {'met' if out['met'] else 'NOT met'} (warm run)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
