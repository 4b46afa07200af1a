"""``repeat-feeding hil``: run a skill through the hardware bridge against simulated devices."""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from ..cli import UsageError, check_robot
from . import _record_args as record_args

if TYPE_CHECKING:
    import numpy as np

    from hw_bridge.child_process import ChildPlacement


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "hil", help="hardware-in-the-loop run of a skill against simulated devices on a virtual CAN bus",
        description=(
            "Plan and validate a skill on a robot, then stream it through the whole hardware bridge "
            "(F/T over CAN, ODrive utensil axes, arm interface, stop monitor, records) against simulated "
            "devices: a MuJoCo arm, ODrive axis simulators and an ATI F/T simulator fed by MuJoCo contact "
            "with a wall halfway along the push, or playing a recorded wrench (--wrench). Each fault in "
            "--faults gets its own run, injected --fault-at seconds after streaming starts, and must end in "
            "a safety stop. "
            "Exit code 0 = every run ended safely as expected, 1 = a check failed, 2 = bad input."),
        epilog=("examples:\n"
                "  repeat-feeding hil --robot franka_panda --skill push_pos_x\n"
                "  repeat-feeding hil --robot franka_panda --skill push_pos_x --faults drop,force_spike --json\n"
                "  repeat-feeding hil --robot kinova_gen3_7dof --skill skewer --log-dir runs/s1 && "
                "repeat-feeding replay runs/s1\n"
                "  repeat-feeding hil --robot franka_panda --skill push_pos_x --wrench mpm_push.npz --clock sim"),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robot", required=True, help="robot name (see `repeat-feeding robots`)")
    p.add_argument("--skill", required=True, help="skill name (see `repeat-feeding validate --help`)")
    p.add_argument("--faults", default="", help="comma-separated faults: drop, delay, duplicate, corrupt, reorder, "
                                               "ft_stuck, ft_silence, utensil_heartbeat_loss, utensil_fault, "
                                               "notifier_death, force_spike")
    p.add_argument("--fault-at", type=float, default=0.3, metavar="S", help="fault start after streaming starts, s (default 0.3)")
    p.add_argument("--rate", type=float, default=500.0, help="control rate, Hz (100..1000, default 500)")
    p.add_argument("--clock", choices=("real", "sim"), default="real",
                   help="real: monotonic clock, devices in their own thread (default); sim: stepped clock, faster than real time")
    p.add_argument("--rt-priority", type=int, default=0, metavar="P",
                   help="with --clock real: run under SCHED_FIFO priority P (1..99) if the system allows it; 0 = normal")
    p.add_argument("--pin-cpu", type=int, default=None, metavar="CPU",
                   help="with --clock real: pin the bridge (this process) to this CPU; pair it with --device-cpus on "
                        "the others so the simulated devices never take the bridge's core (the measured layout: "
                        "hw_bridge/README.md, Benchmark)")
    p.add_argument("--busy-wait", action="store_true",
                   help="with --clock real: the bridge spins through its sleeps and waits instead of blocking, so "
                        "its core never idles (shorter, steadier cycles on a virtual machine; it takes the whole "
                        "core: pair it with --pin-cpu and --device-cpus; normal scheduler only, not with "
                        "--rt-priority)")
    p.add_argument("--device-cpus", metavar="LIST",
                   help="with --clock real: CPUs of the bridge's child processes (simulated devices, Dynamixel "
                        "worker), e.g. 0 or 0,2-3 (default: every CPU)")
    p.add_argument("--wrench", metavar="FILE.npz",
                   help="feed the F/T simulator a recorded wrench instead of MuJoCo contact with a wall: an .npz "
                        "written by hw_bridge.sim.wrench.save_wrench_record, 'series' (K, 7) rows t, F, T in the "
                        "sensor frame (e.g. series_from_mpm(scene.wrench())), played by where the tip is when it "
                        "has 'tip_path_m' (K, 3, plate frame), else by time from the first F/T request")
    p.add_argument("--ft", choices=("ati_can", "netft"), default=None,
                   help="the F/T sensor's link: ati_can (an ATI OEM board on the CAN bus) or netft (an ATI Net F/T "
                        "box, RDT over UDP, simulated on 127.0.0.1); default: the robot "
                        "config's [devices] ft (ati_can when it has none)")
    p.add_argument("--utensil", choices=("odrive", "dynamixel"), default=None,
                   help="the utensil's drives: odrive (two ODrive axes on the CAN bus) or dynamixel (FLAIR's two "
                        "Dynamixel servos, Protocol 2.0, simulated behind a fake serial port); "
                        "default: the robot config's [devices] utensil (odrive when it has none)")
    p.add_argument("--log-dir", metavar="DIR", help="write session logs here (one sub-directory per run)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    record_args.add(p, "each run from its session log after it ended (never from the control loop): setpoints, "
                       "measured F/T force, utensil heartbeats, phases and every stop", default_rate_hz=500.0)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import skills
    from hw_bridge.backends import FtBackend, UtensilBackend
    from hw_bridge.errors import ConfigError
    from hw_bridge.faults import parse_faults
    from hw_bridge.hil import default_wall_at_m, prepare, run_once
    from hw_bridge.sim.wrench import load_wrench_record

    check_robot(args.robot)
    if args.skill not in skills.available():
        raise UsageError(f"unknown skill {args.skill!r}; available: {', '.join(skills.available())}")
    try:
        faults = parse_faults(args.faults)
    except ConfigError as e:
        raise UsageError(f"--faults: {e}") from None
    if not 100.0 <= args.rate <= 1000.0:
        raise UsageError(f"--rate {args.rate}: allowed 100..1000 Hz")
    if args.fault_at <= 0:
        raise UsageError(f"--fault-at {args.fault_at}: must be > 0 s")
    source: str | np.ndarray = "mujoco"  # or a recorded (K, 7) wrench series
    tip_path: np.ndarray | None = None
    if args.wrench:
        try:
            source, tip_path = load_wrench_record(args.wrench)
        except ConfigError as e:
            raise UsageError(f"--wrench: {e}") from None
    if args.busy_wait and args.clock != "real":
        raise UsageError("--busy-wait is for --clock real (a stepped clock never waits)")
    if args.busy_wait and args.rt_priority:
        raise UsageError("--busy-wait with --rt-priority: a real-time thread that never blocks starves the kernel's "
                         "per-CPU work on its core; choose one")
    if args.rt_priority:
        import os

        if not 1 <= args.rt_priority <= 99:
            raise UsageError(f"--rt-priority {args.rt_priority}: allowed 1..99 (0 = off)")
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
        except (PermissionError, OSError, AttributeError) as e:
            print(f"repeat-feeding hil: cannot use SCHED_FIFO ({e}); running on the normal scheduler", file=sys.stderr)
    placement = _placement(args)
    robot, plan, rep = prepare(args.robot, args.skill)
    ft = args.ft or robot.config.devices.ft
    utensil = args.utensil or robot.config.devices.utensil
    if not rep.feasible:
        print(f"repeat-feeding hil: {args.skill} is not feasible on {args.robot}: {'; '.join(rep.reasons[:3])}",
              file=sys.stderr)
        return 1
    wall = default_wall_at_m(robot, plan) if not args.wrench else None
    recorder = record_args.open_recorder(args)
    runs: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="hil-record-") as scratch:
        # a recording is made from the session logs: without --log-dir they go to a scratch folder
        logs = Path(args.log_dir) if args.log_dir else (Path(scratch) if recorder is not None else None)
        try:
            for fault in (faults or (None,)):
                log_dir = logs / (fault or "nominal") if logs is not None else None
                hil_run = run_once(robot, plan, rep.trajectory, fault=fault, fault_at_s=args.fault_at,
                                   rate_hz=args.rate, realtime=args.clock == "real", ft_source=source, wall_at_m=wall,
                                   log_dir=log_dir, ft_tip_path_m=tip_path, ft_backend=FtBackend(ft),
                                   utensil_backend=UtensilBackend(utensil), child_placement=placement,
                                   busy_wait=args.busy_wait)
                runs.append(hil_run.to_dict())
                if recorder is not None and log_dir is not None:
                    from ..recording import record_hil_session

                    record_hil_session(recorder, log_dir, fault or "nominal")
        finally:
            if recorder is not None:
                recorder.close()
    ok = all(all(v for v in r["checks"].values() if isinstance(v, bool)) for r in runs)
    lat = [r["stop_latency_ms"] for r in runs if r["stop_latency_ms"] is not None]
    summary = {
        "robot": args.robot, "skill": args.skill, "faults": list(faults), "ok": ok,
        "cycles": sum(r["cycles"] for r in runs), "rate_hz": args.rate,
        "jitter_p50_us": max(r["jitter_p50_us"] for r in runs), "jitter_p99_us": max(r["jitter_p99_us"] for r in runs),
        "deadline_misses": sum(r["deadline_misses"] for r in runs),
        # one entry per stop, run by run: `run` is the index into `runs`, `t_run_s` the time since
        # that run began (`t_s` is each run's own monotonic clock and does not order across runs)
        "phase_stops": [dict(ps, fault=r["fault"], run=i) for i, r in enumerate(runs) for ps in r["phase_stops"]],
        "safety_stops": [dict(ss, fault=r["fault"], run=i) for i, r in enumerate(runs) for ss in r["safety_stops"]],
        "stop_latency_ms": max(lat) if lat else None,
        "wall_at_m": wall, "wrench": args.wrench,
        "wrench_played_by": None if not args.wrench else ("position" if tip_path is not None else "time"),
        "clock": args.clock, "busy_wait": args.busy_wait, "ft": ft, "utensil": utensil, "runs": runs,
    }
    for s in summary["phase_stops"]:
        s.pop("q", None)
    if args.json:
        print(json.dumps(summary, indent=1, default=float))
    else:
        print(f"hil {args.robot} {args.skill} at {args.rate:.0f} Hz ({args.clock} clock, F/T on {ft}, utensil on {utensil})"
              + (f", wall {wall * 1e3:.1f} mm along the push" if wall is not None else "")
              + (f", F/T from {args.wrench} (by {summary['wrench_played_by']})" if args.wrench else ""))
        for r in runs:
            name = r["fault"] or "nominal"
            stops = "; ".join(f"{s['cause']} @ cycle {s['cycle']}" for s in r["safety_stops"]) or "none"
            phs = ", ".join(f"{p['phase_name']} @ {p['cycle']}" for p in r["phase_stops"]) or "none"
            bad = [k for k, v in r["checks"].items() if v is False]
            if r["checks"].get("after_fault") is False:
                stops += " BEFORE the fault was injected (the loop lost real time or a frame came late)"
            print(f"  {name:24s} cycles {r['cycles']:6d}  jitter p99 {r['jitter_p99_us']:8.1f} us  "
                  f"deadline misses {r['deadline_misses']:3d}  phase stops: {phs}; "
                  f"safety stops: {stops}" + (f"  FAILED: {', '.join(bad)}" if bad else ""))
        misses = summary["deadline_misses"]
        print(("all runs ended as expected" if ok else "some checks FAILED")
              + (f"; {misses} cycle(s) overran their {1e3 / args.rate:.1f} ms period (start lateness + work)" if misses else ""))
    return 0 if ok else 1


def _placement(args: argparse.Namespace) -> ChildPlacement:
    """The bridge's pinning (applied here) and its children's CPUs, from --pin-cpu / --device-cpus.

    Raises:
        UsageError: either flag with --clock sim (nothing runs in real time there), a CPU this
            machine does not have, or a CPU list that is not one.
    """
    from hw_bridge.child_process import ChildPlacement, parse_cpus, pin_to_cpu
    from hw_bridge.errors import ConfigError

    if args.clock != "real" and (args.pin_cpu is not None or args.device_cpus):
        raise UsageError("--pin-cpu and --device-cpus are for --clock real (a stepped run has no child processes)")
    try:
        placement = ChildPlacement(parse_cpus(args.device_cpus) if args.device_cpus else None)
    except ConfigError as e:
        raise UsageError(f"--device-cpus: {e}") from None
    if args.pin_cpu is not None:
        try:
            pin_to_cpu(args.pin_cpu)
        except ConfigError as e:
            raise UsageError(f"--pin-cpu {args.pin_cpu}: {e}") from None
    return placement
