"""``repeat-feeding evaluate``: REPeat vs the baseline without pre-acquisition on the synthetic plates."""
from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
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
                                   "run keeps what it did), and evaluation_plates.csv (per plate: status, "
                                   "error, time) into --out. A rerun with the same --out skips the plates it "
                                   "finished and tries the failed ones again; a failing plate is recorded, not "
                                   "fatal; Ctrl-C or SIGTERM stops the run at once, exit status 130, keeping the plates finished. "
                                   "The intervals are 95 %% over plates (bootstrap). All fifteen fixed "
                                   "plates take ~37 min on two CPU cores.")
    p.add_argument("--plates", default="all",
                   help="'all' (the fifteen fixed plates, default), a comma-separated list (plate_01 ... plate_15), "
                        "or 'generated:N': N plates drawn by perception.synthetic.make_plate, never the fixed ones")
    p.add_argument("--seed", type=int, default=2000,
                   help="first seed of generated plates; plate k has seed SEED+k (default %(default)s)")
    p.add_argument("--levels", default="simple,medium,hard",
                   help="levels of generated plates, taken in turn (default %(default)s)")
    p.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="local: one plate after another in this process (default); ray: one Ray task per plate "
                        "(pip install '.[ray]')")
    p.add_argument("--address", help="with --executor ray: a running cluster ('auto' or HOST:PORT); default: start "
                                     "a local Ray on this machine")
    p.add_argument("--threads-per-task", type=int, default=None, metavar="N",
                   help="simulation threads per plate (MPM and torch); with Ray also the CPUs each task asks for "
                        "(default: Ray 1, local all this process may use)")
    p.add_argument("--robot", default="kinova_gen3_7dof", help="embodiment that validates the plans (default %(default)s)")
    p.add_argument("--out", default="out", help="output directory (default %(default)s)")
    p.add_argument("--quality", choices=[q.value for q in Quality], default=Quality.FAST.value,
                   help="MPM resolution of the simulated candidates (default %(default)s)")
    p.add_argument("--arch", choices=("auto", "cpu", "gpu"), default="auto",
                   help="Taichi backend for MPM: auto tries CUDA, Vulkan, then CPU (default %(default)s)")
    p.add_argument("--candidates", default=",".join(PRE_ACQUISITION_ACTIONS),
                   help="comma-separated pre-acquisition skills to simulate (default: all six)")
    p.add_argument("--checkpoint", help="SPANet-soft checkpoint (default: the bundled feature prior)")
    p.add_argument("--record", action="store_true",
                   help="write a Rerun recording of every plate, OUT/recordings/<plate>.rrd (what `demo --record` "
                        "holds; needs the optional extra: pip install 'repeat-feeding[viz]')")
    p.add_argument("--record-rate", type=float, default=10.0, metavar="HZ",
                   help="with --record: the most particle frames per second of simulated time (default 10)")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..evaluate import (
        CHART_FILE,
        ITEMS_FILE,
        PLATES_FILE,
        SCORES_FILE,
        OutDirError,
        parse_plates,
        run_evaluation,
        write_chart,
        write_scores,
    )
    from ..evaluate_stats import group_scores, plate_changes
    from ..executors import ExecutorUnavailable, PlateRecording, run_local, run_ray
    from ..pipeline import LoopConfig

    try:
        plates = parse_plates(args.plates, args.seed, args.levels)
    except ValueError as e:
        raise UsageError(str(e)) from None
    if args.threads_per_task is not None and args.threads_per_task < 1:
        raise UsageError(f"--threads-per-task {args.threads_per_task}: must be >= 1")
    if args.address and args.executor != "ray":
        raise UsageError("--address is for --executor ray")
    cfg = LoopConfig(robot=args.robot, quality=args.quality, arch=args.arch, checkpoint=args.checkpoint,
                     candidates=tuple(c for c in args.candidates.split(",") if c))
    record = None
    if args.record:
        from ..recording import RecordingUnavailable, RecordOptions, check_available

        try:
            check_available()
            RecordOptions(Path(args.out) / "recordings" / "check.rrd", args.record_rate)  # the rate's check
        except (RecordingUnavailable, ValueError) as e:
            raise UsageError(f"--record: {e}") from None
        record = PlateRecording(str((Path(args.out) / "recordings").resolve()), float(args.record_rate))
    if args.executor == "ray":
        def outcomes(todo):
            return run_ray(todo, cfg, args.threads_per_task, args.address, record=record)
    else:
        def outcomes(todo):
            return run_local(todo, cfg, args.threads_per_task, record)
    from tqdm import tqdm

    out = Path(args.out)
    bar = tqdm(total=len(plates), desc="evaluate", unit="plate", file=sys.stderr, disable=None)
    state = {"done": 0, "failed": 0}

    def step(o) -> None:
        state["failed" if o.error else "done"] += 1
        bar.set_postfix(done=state["done"], failed=state["failed"])
        bar.update(1)

    try:
        with _terminate_as_interrupt():
            summary = run_evaluation(out, plates, cfg, outcomes, on_outcome=step)
    except OutDirError as e:
        raise UsageError(str(e)) from None
    except ExecutorUnavailable as e:
        raise UsageError(str(e)) from None
    except KeyboardInterrupt:
        bar.close()
        print(f"interrupted: the plates finished so far are in {out / ITEMS_FILE}; run the same command again "
              "to go on from there", file=sys.stderr)
        return 130
    bar.close()
    if summary.skipped:
        print(f"{summary.skipped} plate(s) already done in {out} (skipped)", file=sys.stderr)
    for f in summary.failures:
        print(f"FAILED {f['plate']} (level {f['level']}, seed {f['seed']}): {f['error']}", file=sys.stderr)
    if not summary.rows:
        print("no plate finished: nothing to score", file=sys.stderr)
        return 1
    groups = group_scores(summary.rows)
    write_scores(out / SCORES_FILE, groups)
    write_chart(out / CHART_FILE, groups)
    print(f"{'group':18s} {'items':>5s} {'plates':>6s} {'baseline':>9s} {'REPeat':>7s} {'gain (95 % over plates)':>24s}")
    for g in groups:
        print(f"{g.group:18s} {g.items:5d} {g.plates:6d} {g.baseline:9.2f} {g.repeat:7.2f} "
              f"{g.gain:+7.2f} [{g.gain_ci[0]:+.2f}, {g.gain_ci[1]:+.2f}]")
    ch = plate_changes(summary.rows)
    print(f"plates: {ch.gained} gained, {ch.lost} lost, {ch.unchanged} unchanged")
    for kind in ("gained", "lost"):
        if ch.why[kind]:
            print(f"  items {kind} by steps: " + ", ".join(f"{k} ({v})" for k, v in ch.why[kind].items()))
    print(f"wrote {out / SCORES_FILE}, {out / CHART_FILE}, {out / ITEMS_FILE}, {out / PLATES_FILE}")
    return 0 if not summary.failures else 1


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signal.Signals(signum).name}")


@contextlib.contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM (a scheduler's or `kill`'s stop) ends the run as Ctrl-C does: the plates finished
    are on disk, Ray's pending tasks are cancelled, the exit status is 130. Python's default for
    SIGTERM would end the process without running any of that."""
    if threading.current_thread() is not threading.main_thread():  # signals reach the main thread only
        yield
        return
    before = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, before)
