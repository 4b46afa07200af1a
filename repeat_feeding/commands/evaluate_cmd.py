"""``repeat-feeding evaluate``: REPeat vs the baseline without pre-acquisition on the synthetic plates."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..cli import UsageError
from ..decision import PRE_ACQUISITION_ACTIONS
from ..quality import Quality


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="REPeat vs the baseline (no pre-acquisition) on the synthetic plates",
                       description="Run the REPeat loop on the synthetic plates and compare the predicted success "
                                   "of the final acquisition with the baseline that acquires directly; writes "
                                   "evaluation.csv and evaluation.png (per food and overall) and "
                                   "evaluation_items.csv (per item: labels, both predictions, the chosen steps, "
                                   "each simulated candidate; written as each plate finishes, so an interrupted "
                                   "run keeps what it did) into --out. All fifteen plates take ~18 min on two "
                                   "CPU cores.")
    p.add_argument("--plates", default="all", help="'all' (default) or a comma-separated list (plate_01 ... plate_15)")
    p.add_argument("--robot", default="kinova_gen3_7dof", help="embodiment that validates the plans (default %(default)s)")
    p.add_argument("--out", default="out", help="output directory (default %(default)s)")
    p.add_argument("--quality", choices=[q.value for q in Quality], default=Quality.FAST.value,
                   help="MPM resolution of the simulated candidates (default %(default)s)")
    p.add_argument("--arch", choices=("auto", "cpu", "gpu"), default="auto",
                   help="Taichi backend for MPM: auto tries CUDA, Vulkan, then CPU (default %(default)s)")
    p.add_argument("--candidates", default=",".join(PRE_ACQUISITION_ACTIONS),
                   help="comma-separated pre-acquisition skills to simulate (default: all six)")
    p.add_argument("--checkpoint", help="SPANet-soft checkpoint (default: the bundled feature prior)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..evaluate import evaluate, parse_plates, write_chart, write_csv
    from ..pipeline import LoopConfig

    try:
        plates = parse_plates(args.plates)
    except ValueError as e:
        raise UsageError(str(e)) from None
    cfg = LoopConfig(robot=args.robot, quality=args.quality, arch=args.arch, checkpoint=args.checkpoint,
                     candidates=tuple(c for c in args.candidates.split(",") if c))
    from tqdm import tqdm

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bar = tqdm(plates, desc="evaluate", unit="plate", file=sys.stderr, disable=None)
    scores, _ = evaluate(bar, cfg, items_csv=out / "evaluation_items.csv")
    write_csv(out / "evaluation.csv", scores)
    write_chart(out / "evaluation.png", scores)
    print(f"{'food':18s} {'items':>5s} {'baseline':>9s} {'REPeat':>7s}")
    for s in scores:
        print(f"{s.food_class:18s} {s.items:5d} {s.baseline:9.2f} {s.repeat:7.2f}")
    print(f"wrote {out / 'evaluation.csv'}, {out / 'evaluation.png'}, {out / 'evaluation_items.csv'}")
    return 0
