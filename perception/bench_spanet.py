"""Benchmark: SPANet-soft forward time for a batch of crops on this machine.

    python -m perception.bench_spanet [--batch 5] [--repeats 50] [--threads 1]

Prints one JSON object (machine-readable) and one human line. Budget (issue 6): a batch of
5 crops in <= 50 ms on a 2-core CPU. The median of ``--repeats`` timed calls after warm-up
is the figure (the machine is shared; the median resists other processes' bursts); p90 is
reported too. Exit code 0 within budget, 1 over it. Random weights: the forward cost does
not depend on the values.

One torch thread by default: on a 2-core machine shared with other jobs, two intra-op threads
stall whenever another process holds a core, while one thread does not (figures in the
README); with both cores free two threads are faster.
``--threads 2`` (or 0 for torch's default) measures the other setting.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

BUDGET_MS = 50.0


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m perception.bench_spanet", description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=5, help="crops per forward (default 5)")
    ap.add_argument("--repeats", type=int, default=50, help="timed forwards (default 50)")
    ap.add_argument("--warmup", type=int, default=5, help="untimed forwards first (default 5)")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads; 0 = torch's default (default 1)")
    args = ap.parse_args(argv)
    if args.batch < 1 or args.repeats < 1 or args.warmup < 0 or args.threads < 0:
        print("bench_spanet: error: --batch and --repeats must be >= 1, --warmup and --threads >= 0", file=sys.stderr)
        return 2

    import torch

    from perception.spanet_soft import ARCHITECTURE, CROP_SIZE, SpanetSoft

    if args.threads > 0:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    model = SpanetSoft().eval()
    crops = torch.rand(args.batch, 3, CROP_SIZE, CROP_SIZE)
    env = torch.nn.functional.one_hot(torch.arange(args.batch) % 2, 2).float()
    size = torch.nn.functional.one_hot((torch.arange(args.batch) // 2) % 2, 2).float()
    times = []
    with torch.inference_mode():
        for _ in range(args.warmup):
            model(crops, env, size)
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            model(crops, env, size)
            times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    median = statistics.median(times)
    p90 = times[min(len(times) - 1, int(0.9 * len(times)))]
    budget = BUDGET_MS * args.batch / 5.0
    result = {
        "benchmark": "spanet_soft_forward",
        "architecture": ARCHITECTURE,
        "batch": args.batch,
        "input": [args.batch, 3, CROP_SIZE, CROP_SIZE],
        "repeats": args.repeats,
        "median_ms": round(median, 2),
        "p90_ms": round(p90, 2),
        "min_ms": round(times[0], 2),
        "budget_ms": budget,
        "within_budget": median <= budget,
        "parameters": sum(p.numel() for p in model.parameters()),
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "cpu": _cpu_name(),
    }
    print(json.dumps(result))
    verdict = "within" if result["within_budget"] else "OVER"
    print(
        f"SPANet-soft forward of {args.batch} crops: median {median:.1f} ms (p90 {p90:.1f} ms, "
        f"{torch.get_num_threads()} threads, {os.cpu_count()} CPUs): {verdict} the {budget:.0f} ms budget"
    )
    return 0 if result["within_budget"] else 1


if __name__ == "__main__":
    sys.exit(main())
