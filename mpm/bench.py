"""Benchmark: particle-substeps per second of a standard scene, and the comparisons.

    python -m mpm.bench --json                  # the standard scene (fluid, fork + plate on)
    python -m mpm.bench --compare-reference     # + Taichi's mpm3d reference, elastic, batching

The standard scene matches the reference's size: 8,192 particles on a 32-node grid (``--large``:
65,536 on 64). Our scene has the plate SDF and a moving fork SDF active, so the figure includes
every per-node contact test and the per-substep plan sampling in Python. Timings interleave the
contenders and keep each one's best of ``--repeats`` rounds, because the CPU is shared.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass

import numpy as np

import skills
from skills.geometry import tine_frame

from . import materials, runtime
from .scene import Scene

DX_M = 0.004  # grid spacing of the standard scene, m


@dataclass(frozen=True)
class Sizes:
    """Reference sizes: nodes per side and particles (mpm3d: n_grid^3 / 4)."""

    n_grid: int
    particles: int
    ref_dt: float


STANDARD = Sizes(32, 32**3 // 4, 4e-4)
LARGE = Sizes(64, 64**3 // 4, 2e-4)


def _push_plan(direction: tuple[float, float], half: float, z: float, duration_s: float) -> skills.SkillPlan:
    """A fork sweeping through the food along ``direction`` (plate frame), tines down."""
    d = np.array([direction[0], direction[1], 0.0])
    q = tine_frame(np.array([0.0, 0.0, -1.0]), np.array([-d[1], d[0], 0.0]))
    p0, p1 = -half * d + (0, 0, z), half * d + (0, 0, z)
    t = np.array([0.0, duration_s])
    phase = skills.Phase("push", t, np.stack([p0, p1]), np.stack([q, q]), np.zeros(2), np.zeros(2), 1e3, None, True)
    return skills.SkillPlan("bench_push", (phase,))


def standard_scene(
    material, sizes: Sizes = STANDARD, batch: int = 1, directions=((1.0, 0.0),), arch: str = "auto",
    side_aware: bool = True,
) -> Scene:
    """The benchmark scene: a block of ``sizes.particles`` particles on a plate, fork sweeping.

    The domain has ``sizes.n_grid`` nodes per side (dx = 4 mm); the block holds 4 particles
    per cell like the reference's; one plan per copy (``directions`` cycles).
    """
    L = (sizes.n_grid - 1) * DX_M
    lo = np.array([-L / 2, -L / 2, -0.2 * L])
    s = Scene(lower=lo, upper=lo + L, dx=DX_M, arch=arch, seed=0, batch=batch, dt=1e-4, side_aware_fork=side_aware)
    side = (sizes.particles / 4.0) ** (1 / 3) * DX_M
    s.add_box(material, (-side / 2, -side / 2, 0.001), (side / 2, side / 2, 0.001 + side), particles_per_cell=4)
    s.add_plate(skills.Plate(radius_m=0.3 * L, rim_height_m=0.1 * L), friction=0.5)
    plans = [_push_plan(directions[k % len(directions)], 0.4 * L, 0.5 * side, 2.0) for k in range(batch)]
    s.add_fork(plans if batch > 1 else plans[0], friction=0.3, ft_rate_hz=500)
    return s


FLUID = materials.HerschelBulkley(density=1000.0, bulk_modulus=4e4, yield_stress=0.0, consistency=1e-3, flow_index=1.0, name="water")
ELASTIC = materials.Elastic(E=5e3, nu=0.3, density=1050.0, name="jelly")


def _runtime() -> runtime.Runtime:
    """The running Taichi runtime (a scene has been built by then)."""
    rt = runtime.current()
    if rt is None:
        raise RuntimeError("mpm.bench: no Taichi runtime yet (build a scene first)")
    return rt


class _Timer:
    """Runs ``step(n)`` after a warm-up and reports the best particle-substeps per second."""

    def __init__(self, name: str, step, particles: int, grid: int):
        self.name, self.step, self.particles, self.grid = name, step, particles, grid
        self.best = 0.0  # per wall-clock second
        self.best_cpu = 0.0  # per CPU second of this process (less sensitive to other load)
        self.step(3)  # compile (or load from the offline cache)

    def round(self, substeps: int) -> None:
        import taichi as ti

        ti.sync()
        t, c = time.perf_counter(), time.process_time()
        self.step(substeps)
        ti.sync()
        wall, cpu = time.perf_counter() - t, time.process_time() - c
        self.best = max(self.best, substeps * self.particles / wall)
        self.best_cpu = max(self.best_cpu, substeps * self.particles / max(cpu, 1e-9))


def _scene_timer(name: str, scene: Scene, grid: int) -> _Timer:
    return _Timer(name, scene.step, scene.n_particles * scene.batch, grid)


def run_standard(sizes: Sizes = STANDARD, substeps: int = 200, repeats: int = 3, arch: str = "auto") -> dict:
    """The --json figures: our fluid model on the standard scene."""
    s = standard_scene(FLUID, sizes, arch=arch)
    tm = _scene_timer("fluid", s, sizes.n_grid)
    for _ in range(repeats):
        tm.round(substeps)
    return {
        "particles": s.n_particles,
        "grid": list(s.n_nodes),
        "substeps": substeps,
        "arch": _runtime().arch,
        "particle_substeps_per_s": tm.best,
        "model": "HerschelBulkley (Newtonian)",
        "dt_s": s.dt,
        "fork": True,
        "plate": True,
        "cpu_threads": _runtime().cpu_threads,
    }


def compare_reference(sizes: Sizes = STANDARD, substeps: int = 150, repeats: int = 3, batch: int = 8, arch: str = "auto") -> dict:
    """Reference mpm3d vs our fluid and elastic models, interleaved; plus the batching gain."""
    from .reference_mpm3d import MPM3D

    runtime.ensure(arch)
    ref = MPM3D(sizes.n_grid, sizes.ref_dt)

    def ref_step(n: int) -> None:
        for _ in range(n):
            ref.substep()

    timers = [
        _Timer("reference_mpm3d", ref_step, ref.n_particles, sizes.n_grid),
        _scene_timer("fluid", standard_scene(FLUID, sizes, arch=arch), sizes.n_grid),
        _scene_timer("elastic", standard_scene(ELASTIC, sizes, arch=arch), sizes.n_grid),
        # the cost of the side-aware fork transfers: the same elastic scene without them
        _scene_timer("elastic_plain_fork", standard_scene(ELASTIC, sizes, arch=arch, side_aware=False), sizes.n_grid),
    ]
    # batching: K candidates of a small scene (1/8 of the standard) in one simulation vs K runs
    small = Sizes(sizes.n_grid, max(1024, sizes.particles // 8), sizes.ref_dt)
    dirs = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0))
    batched = standard_scene(ELASTIC, small, batch=batch, directions=dirs, arch=arch)
    singles = [standard_scene(ELASTIC, small, directions=(dirs[k % 4],), arch=arch) for k in range(batch)]

    def seq_step(n: int) -> None:
        for sc in singles:
            sc.step(n)

    timers.append(_scene_timer(f"batched_x{batch}", batched, sizes.n_grid))
    timers.append(_Timer(f"sequential_x{batch}", seq_step, singles[0].n_particles * batch, sizes.n_grid))
    for _ in range(repeats):
        for tm in timers:
            tm.round(substeps)
    best = {tm.name: tm.best for tm in timers}
    cpu = {tm.name: tm.best_cpu for tm in timers}
    ref_pss = best["reference_mpm3d"]
    return {
        "arch": _runtime().arch,
        "cpu_threads": _runtime().cpu_threads,
        "grid": sizes.n_grid,
        "substeps_per_round": substeps,
        "repeats": repeats,
        "reference_mpm3d": {"particles": ref.n_particles, "particle_substeps_per_s": ref_pss},
        "fluid": {
            "particles": timers[1].particles,
            "particle_substeps_per_s": best["fluid"],
            "ratio_to_reference": best["fluid"] / ref_pss,
            "ratio_to_reference_cpu_time": cpu["fluid"] / cpu["reference_mpm3d"],
            "target": 1.0,
        },
        "elastic": {
            "particles": timers[2].particles,
            "particle_substeps_per_s": best["elastic"],
            "ratio_to_reference": best["elastic"] / ref_pss,
            "ratio_to_reference_cpu_time": cpu["elastic"] / cpu["reference_mpm3d"],
            "target": 0.6,
        },
        "side_aware_fork": {
            "with_particle_substeps_per_s": best["elastic"],
            "without_particle_substeps_per_s": best["elastic_plain_fork"],
            "cost": best["elastic_plain_fork"] / best["elastic"] - 1.0,
        },
        "batch": {
            "copies": batch,
            "particles_per_copy": singles[0].n_particles,
            "batched_particle_substeps_per_s": best[f"batched_x{batch}"],
            "sequential_particle_substeps_per_s": best[f"sequential_x{batch}"],
            "gain": best[f"batched_x{batch}"] / best[f"sequential_x{batch}"],
        },
    }


def _print_compare(r: dict) -> None:
    ref = r["reference_mpm3d"]
    print(f"arch {r['arch']} ({r['cpu_threads']} CPU threads), grid {r['grid']}, best of {r['repeats']} x {r['substeps_per_round']} substeps")
    print(f"  reference mpm3d  {ref['particles']:>7} particles  {ref['particle_substeps_per_s'] / 1e6:7.3f} M particle-substeps/s")
    for k in ("fluid", "elastic"):
        m = r[k]
        ok = "ok" if m["ratio_to_reference"] >= m["target"] else "BELOW TARGET"
        print(f"  ours, {k:<9}  {m['particles']:>7} particles  {m['particle_substeps_per_s'] / 1e6:7.3f} M  "
              f"= {m['ratio_to_reference']:.2f}x reference (target >= {m['target']}x: {ok}; "
              f"per CPU second {m['ratio_to_reference_cpu_time']:.2f}x)")
    sa = r["side_aware_fork"]
    print(f"  side-aware fork transfers (elastic): {sa['with_particle_substeps_per_s'] / 1e6:.3f} M with, "
          f"{sa['without_particle_substeps_per_s'] / 1e6:.3f} M without: {100 * sa['cost']:+.0f} % time")
    b = r["batch"]
    print(f"  batch of {b['copies']} x {b['particles_per_copy']} particles: batched {b['batched_particle_substeps_per_s'] / 1e6:.3f} M, "
          f"sequential {b['sequential_particle_substeps_per_s'] / 1e6:.3f} M: gain {b['gain']:.2f}x")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m mpm.bench", description=__doc__.split("\n")[0])
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--compare-reference", action="store_true", help="run Taichi's mpm3d reference side by side")
    ap.add_argument("--large", action="store_true", help="65,536 particles on a 64-node grid")
    ap.add_argument("--substeps", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--arch", default="auto", choices=runtime.ARCHES)
    a = ap.parse_args(argv)
    sizes = LARGE if a.large else STANDARD
    if a.compare_reference:
        r = compare_reference(sizes, a.substeps, a.repeats, a.batch, a.arch)
        if a.json:
            print(json.dumps(r, indent=2))
        else:
            _print_compare(r)
        return 0
    r = run_standard(sizes, a.substeps, a.repeats, a.arch)
    if a.json:
        print(json.dumps(r))
    else:
        print(f"{r['particles']} particles, grid {r['grid']}, {r['arch']}: "
              f"{r['particle_substeps_per_s'] / 1e6:.3f} M particle-substeps/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
