"""Accuracy and speed of perception over the fifteen fixed synthetic plates.

    python -m perception.bench            # a table per level
    python -m perception.bench --json     # one JSON object
    python -m perception.bench --plates plate_01 plate_11 --no-particles
    python -m perception.bench --held-out 10   # 10 fresh plates per level, never tuned on
    python -m perception.bench --real tests/data/real_plates   # real frames (perception.bench_real)

For each plate: segment (classical), match instances to ground truth (greedy by IoU, one to
one), Real2Sim (food items; meshes and particles unless --no-particles), then per level:
mean instance-mask IoU (an unmatched ground-truth item counts 0), centroid error (plate frame,
mm), volume error (|V - V_true| / V_true), environment, bite-size and class accuracy, spurious
instances (matched to nothing), and mean times. Targets (issue 5): IoU >= 0.9, centroid
<= 3 mm, volume <= 15 %, environment and bite size >= 95 %; a target is met when the level's
mean meets it. Exit code 0 when every level meets every target, 1 otherwise.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

TARGETS = {"iou": 0.9, "centroid_mm": 3.0, "volume_err": 0.15, "environment_acc": 0.95, "bite_acc": 0.95}


def match(pred_masks: list[np.ndarray], true_masks: list[np.ndarray]) -> list[tuple[int, int, float]]:
    """Greedy one-to-one matching by IoU: [(true index, pred index or -1, IoU)]."""
    pairs = []
    for t, tm in enumerate(true_masks):
        for p, pm in enumerate(pred_masks):
            inter = int((tm & pm).sum())
            if inter:
                pairs.append((inter / int((tm | pm).sum()), t, p))
    pairs.sort(reverse=True)
    used_t, used_p, out = set(), set(), {}
    for iou, t, p in pairs:
        if t not in used_t and p not in used_p:
            used_t.add(t)
            used_p.add(p)
            out[t] = (p, iou)
    return [(t, *out.get(t, (-1, 0.0))) for t in range(len(true_masks))]


def evaluate_plate(name: str, particles: bool = True) -> dict:
    """Metrics of one fixed plate (per item) and its timings."""
    from . import synthetic

    return evaluate(*synthetic.load_plate(name), name=name, particles=particles)


def evaluate(obs, gt, name: str, particles: bool = True) -> dict:
    """Metrics (per item) and timings of segment + real2sim on one synthetic plate."""
    from .real2sim import real2sim
    from .segment import segment

    t0 = time.perf_counter()
    inst = segment(obs)
    t1 = time.perf_counter()
    content = real2sim(obs, inst, gt.plate, make_particles=particles)
    t2 = time.perf_counter()
    items = []
    m = match([i.mask for i in inst], list(gt.masks))
    for t, p, iou in m:
        g = gt.items[t]
        row = {"food": g.food_class, "iou": iou, "matched": p >= 0}
        if p >= 0:
            it = content.items[p].item
            row.update(
                centroid_mm=1000 * float(np.hypot(it.centroid_m[0] - g.centroid_m[0], it.centroid_m[1] - g.centroid_m[1])),
                volume_err=abs(it.volume_m3 - g.volume_m3) / g.volume_m3,
                environment_ok=it.environment == g.environment, bite_ok=it.bite_sized == g.bite_sized,
                class_ok=it.food_class == g.food_class,
            )
        items.append(row)
    spurious = len(inst) - sum(1 for _, p, _ in m if p >= 0)
    return {"plate": name, "level": gt.level, "items": items, "spurious": spurious,
            "segment_s": t1 - t0, "real2sim_s": t2 - t1, "particles": content.n_particles}


def summarize(plates: list[dict]) -> dict:
    """Per-level means over items (unmatched items: IoU 0, and they fail every other check)."""
    out = {}
    for level in ("simple", "medium", "hard", "all"):
        ps = [p for p in plates if level == "all" or p["level"] == level]
        if not ps:
            continue
        its = [i for p in ps for i in p["items"]]
        got = [i for i in its if i["matched"]]
        n = len(its)
        out[level] = {
            "plates": len(ps), "items": n,
            "iou": float(np.mean([i["iou"] for i in its])),
            "centroid_mm": float(np.mean([i["centroid_mm"] for i in got])) if got else float("nan"),
            "centroid_mm_max": float(np.max([i["centroid_mm"] for i in got])) if got else float("nan"),
            "volume_err": float(np.mean([i["volume_err"] for i in got])) if got else float("nan"),
            "volume_err_max": float(np.max([i["volume_err"] for i in got])) if got else float("nan"),
            "environment_acc": sum(i.get("environment_ok", False) for i in its) / n,
            "bite_acc": sum(i.get("bite_ok", False) for i in its) / n,
            "class_acc": sum(i.get("class_ok", False) for i in its) / n,
            "spurious": int(sum(p["spurious"] for p in ps)),
            "segment_ms": 1000 * float(np.mean([p["segment_s"] for p in ps])),
            "real2sim_ms": 1000 * float(np.mean([p["real2sim_s"] for p in ps])),
            "particles": float(np.mean([p["particles"] for p in ps])),
        }
        out[level]["meets"] = {
            k: bool(out[level][k] >= v) if k in ("iou", "environment_acc", "bite_acc") else bool(out[level][k] <= v)
            for k, v in TARGETS.items()
        }
    return out


def table(summary: dict) -> str:
    head = ("level", "items", "IoU", "centroid mm (max)", "volume err % (max)", "env %", "bite %", "class %",
            "spurious", "segment ms", "real2sim ms", "particles")
    rows = [head]
    for level, s in summary.items():
        rows.append((level, str(s["items"]), f"{s['iou']:.3f}", f"{s['centroid_mm']:.2f} ({s['centroid_mm_max']:.1f})",
                     f"{100 * s['volume_err']:.1f} ({100 * s['volume_err_max']:.0f})", f"{100 * s['environment_acc']:.0f}",
                     f"{100 * s['bite_acc']:.0f}", f"{100 * s['class_acc']:.0f}", str(s["spurious"]),
                     f"{s['segment_ms']:.0f}", f"{s['real2sim_ms']:.0f}", f"{s['particles']:.0f}"))
    w = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["| " + " | ".join(c.ljust(w[i]) for i, c in enumerate(r)) + " |" for r in rows]
    lines.insert(1, "|" + "|".join("-" * (x + 2) for x in w) + "|")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from .synthetic import PLATE_NAMES

    ap = argparse.ArgumentParser(prog="python -m perception.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ap.add_argument("--plates", nargs="*", default=list(PLATE_NAMES), help="plate names (default: all fifteen)")
    ap.add_argument("--no-particles", action="store_true", help="skip meshing and particle sampling")
    ap.add_argument("--held-out", type=int, default=0, metavar="N",
                    help="instead of the fixed plates, N fresh plates per level (seeds 2000 .. 2000+N-1)")
    ap.add_argument("--real", metavar="DIR",
                    help="instead, score real RGB-D frames with hand-drawn annotations (the layout of "
                         "tests/data/real_plates: annotations.json, <name>_rgb.jpg, <name>_depth.png, camera.json): "
                         "item recall, spurious instances on and off the plate and on the fork, plate centre error")
    ap.add_argument("--camera", metavar="FILE", help="with --real: the intrinsics file (default DIR/camera.json)")
    ap.add_argument("--pictures", metavar="DIR", help="with --real: write an overlay picture per frame here")
    args = ap.parse_args(argv)
    import contextlib

    if args.real:
        from .bench_real import AnnotationError, run
        from .errors import PerceptionError

        try:
            return run(args.real, args.camera, args.json, args.pictures)
        except (AnnotationError, PerceptionError) as e:
            ap.error(str(e))

    from .synthetic import make_plate

    # Taichi (imported by the renderer) prints a banner on stdout; keep stdout for the result
    with contextlib.redirect_stdout(sys.stderr):
        if args.held_out > 0:
            plates = [evaluate(*make_plate(level, seed), name=f"{level}-{seed}", particles=not args.no_particles)
                      for level in ("simple", "medium", "hard") for seed in range(2000, 2000 + args.held_out)]
        else:
            plates = [evaluate_plate(n, particles=not args.no_particles) for n in args.plates]
    summary = summarize(plates)
    ok = all(all(s["meets"].values()) for s in summary.values())
    if args.json:
        print(json.dumps({"targets": TARGETS, "summary": summary, "plates": plates, "all_targets_met": ok}, indent=1))
    else:
        print(table(summary))
        for level, s in summary.items():
            missed = [k for k, v in s["meets"].items() if not v]
            if missed:
                print(f"{level}: misses {', '.join(missed)}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
