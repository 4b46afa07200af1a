"""``python -m hw_bridge.bench``: the bridge against the simulated devices in real time.

1. Streaming (``--repeats`` times, each run reported, with the spread): ``--seconds`` (10) at
   1 kHz and at 500 Hz on the monotonic clock, the push plan on
   the MuJoCo contact F/T source (held at its end if the plan is shorter): cycle-start lateness
   (jitter) p50 / p99 / max and deadline misses (cycle work running past the next cycle's start);
   then 500 Hz again writing a session log (every cycle and CAN frame, in a temporary folder),
   side by side with the run without, 500 Hz with the F/T on a (simulated) Net F/T over UDP, and
   500 Hz with FLAIR's devices (the Net F/T and the Dynamixel utensil, the servos behind a
   pseudo-terminal and the utensil's worker in a process of its own, ``--dynamixel-worker
   process``, or a thread of the bridge's, ``thread``).
2. Stop latency: ``--trials`` (30) short runs at 1 kHz with a force spike over the limit at a
   random time; the latency is from the over-threshold F/T frame on the bus to the bridge's STOP
   frame on the bus (timestamps of a passive node on the same virtual bus); then the same with
   the Net F/T, from the client's receipt of the over-threshold record to the STOP frame, and
   with FLAIR's devices (the Net F/T and the Dynamixel utensil).

The simulated devices run in a process of their own (``--devices process``, the default; CAN
over a UDP bus between the processes) or as threads of the bridge's process (``--devices
thread``). Every row also says where a cycle's time goes (F/T request and reply, decision,
setpoints, records, heartbeat). The report names the load average at the start, the scheduler
(``--rt-priority P`` for SCHED_FIFO, which needs CAP_SYS_NICE or root) and the pinning
(``--pin-cpu N``; or ``taskset -c N python -m hw_bridge.bench``) and where the bridge's child
processes run (``--device-cpus``, ``--device-nice``); ``--busy-core`` keeps one core
busy with another process meanwhile. Each row reports the share of CPU time the hypervisor
stole meanwhile (/proc/stat): on a virtual machine a row with steal time measured the host, not
the bridge. The targets are judged over the repeats (see :func:`judge`).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys

import numpy as np

from .backends import DynamixelWorker, FtBackend, UtensilBackend
from .child_process import ChildPlacement, parse_cpus, pin_to_cpu
from .errors import ConfigError
from .hil import prepare, run_once
from .sim.wrench import no_wrench
from .streamer import Stage

TARGET_P99_JITTER_US_500HZ = 200.0  # idle, in at least 80 % of the repeats
TARGET_P99_JITTER_US_500HZ_ALL = 500.0  # in every repeat, idle or with a core kept busy
TARGET_MISSES_PER_10K_1KHZ = 10.0  # in at least 80 % of the repeats
TARGET_P99_WORK_US_500HZ = 300.0  # the bridge's own work per cycle (less the F/T wait), every repeat
TARGET_P99_STOP_LATENCY_MS = 2.0


def judge(repeats: list[list[dict]], stop_latency_p99_ms: float, busy_core: bool) -> dict:
    """Each target of issue 17 against the repeats (rows: 1 kHz first, then 500 Hz): True / False
    per target. Idle: 500 Hz p99 jitter <= 200 us in 80 % of the runs and <= 500 us in all;
    with a core kept busy only the 500 us bound applies; 1 kHz at most 10 deadline misses per
    10,000 cycles in 80 % of the runs; the 500 Hz bridge work p99 (the cycle less its wait for the
    F/T reply, which is the device's time) <= 300 us in every run; no
    run of the 500 Hz row ended in a safety stop; stop latency p99 <= 2 ms (``stop_latency_p99_ms``:
    the slowest of the device pairs measured)."""
    n = len(repeats)
    need = math.ceil(0.8 * n - 1e-9)
    r500 = [rr[1] for rr in repeats]
    r1k = [rr[0] for rr in repeats]
    out = {
        "jitter_500hz_all_runs": all(r["jitter_p99_us"] <= TARGET_P99_JITTER_US_500HZ_ALL for r in r500),
        "misses_1khz": sum(r["deadline_misses"] * 1e4 / max(r["cycles"], 1) <= TARGET_MISSES_PER_10K_1KHZ
                           for r in r1k) >= need,
        "work_500hz": all(r["work_p99_us"] <= TARGET_P99_WORK_US_500HZ for r in r500),
        "no_safety_stop_500hz": not any(r["safety_stops"] for r in r500),
        "stop_latency": bool(stop_latency_p99_ms <= TARGET_P99_STOP_LATENCY_MS),
    }
    if not busy_core:
        out["jitter_500hz_most_runs"] = sum(r["jitter_p99_us"] <= TARGET_P99_JITTER_US_500HZ for r in r500) >= need
    return out


def cpu_times() -> list[int] | None:
    """The machine's CPU time counters (/proc/stat's "cpu" line: user, nice, system, idle, iowait,
    irq, softirq, steal, ...), jiffies; None where there is no /proc/stat."""
    try:
        with open("/proc/stat") as f:
            line = f.readline().split()
    except OSError:
        return None
    return [int(v) for v in line[1:]] if line and line[0] == "cpu" else None


def steal_pct(before: list[int] | None, after: list[int] | None) -> float | None:
    """Share of the machine's CPU time the hypervisor gave to others between two
    :func:`cpu_times` (steal, the 8th counter), %; None where it is unknown. A virtual machine
    with steal time deschedules the bridge for whole milliseconds: jitter measured then is the
    host's, not the bridge's."""
    if before is None or after is None or len(before) < 8 or len(after) < 8:
        return None
    d = [b - a for a, b in zip(before, after, strict=False)]
    total = sum(d[:8])
    return 100.0 * d[7] / total if total > 0 else None


def _stream(robot, plan, traj, rate_hz: float, seconds: float, log: bool = False,
            ft: FtBackend = FtBackend.ATI_CAN, utensil: UtensilBackend = UtensilBackend.ODRIVE,
            devices: str = "process", dxl_worker: DynamixelWorker = DynamixelWorker.PROCESS,
            placement: ChildPlacement = ChildPlacement(), busy_wait: bool = False) -> dict:
    import tempfile

    in_process = devices == "thread"
    cpu0 = cpu_times()
    with tempfile.TemporaryDirectory() as tmp:
        run = run_once(robot, plan, traj, rate_hz=rate_hz, realtime=True, max_duration_s=seconds,
                       hold_after_s=seconds, bus_monitor=False, log_dir=f"{tmp}/session" if log else None,
                       ft_backend=ft, utensil_backend=utensil, device_process=not in_process,
                       dynamixel_worker=dxl_worker, child_placement=placement, busy_wait=busy_wait)
    steal = steal_pct(cpu0, cpu_times())
    r = run.result
    return {"rate_hz": rate_hz, "ft": ft.value, "utensil": utensil.value, "session_log": log, "steal_pct": steal,
            "devices": "thread" if in_process else "process",
            "dynamixel_worker": dxl_worker.value if utensil is UtensilBackend.DYNAMIXEL and not in_process else None,
            "seconds": seconds, "cycles": r.cycles,
            "jitter_p50_us": r.jitter_us(50),
            "jitter_p99_us": r.jitter_us(99), "jitter_max_us": float(r.lateness_us.max()),
            "busy_p50_us": float(np.percentile(r.busy_us, 50)), "busy_p99_us": float(np.percentile(r.busy_us, 99)),
            "work_p50_us": float(np.percentile(r.work_us(), 50)), "work_p99_us": float(np.percentile(r.work_us(), 99)),
            "stage_p50_us": {st.name.lower(): float(np.percentile(r.stage_us[:, st], 50)) for st in Stage},
            "stage_p99_us": {st.name.lower(): float(np.percentile(r.stage_us[:, st], 99)) for st in Stage},
            "deadline_misses": r.deadline_misses, "safety_stops": r.safety_stop_records()}


def _latency(robot, plan, traj, trials: int, seed: int, ft: FtBackend = FtBackend.ATI_CAN,
             devices: str = "process", utensil: UtensilBackend = UtensilBackend.ODRIVE,
             dxl_worker: DynamixelWorker = DynamixelWorker.PROCESS, placement: ChildPlacement = ChildPlacement(),
             busy_wait: bool = False) -> dict:
    rng = np.random.default_rng(seed)
    zero = no_wrench  # no contact needed: the spike is the load
    lat = []
    unmeasured = []  # why a trial gave no figure: what stopped it before the spike (a stall of the machine)
    for _ in range(trials):
        run = run_once(robot, plan, traj, fault="force_spike", fault_at_s=float(rng.uniform(0.03, 0.08)),
                       rate_hz=1000.0, realtime=True, ft_source=zero, max_duration_s=0.3, ft_backend=ft,
                       device_process=devices == "process", utensil_backend=utensil, dynamixel_worker=dxl_worker,
                       child_placement=placement, busy_wait=busy_wait)
        if run.stop_latency_ms is not None:
            lat.append(run.stop_latency_ms)
        else:
            first = run.result.safety_stop_records()[:1]
            unmeasured.append(first[0]["cause"] if first else "no stop")
    a = np.array(lat) if lat else np.array([np.nan])
    return {"ft": ft.value, "utensil": utensil.value, "trials": trials, "measured": len(lat), "unmeasured": unmeasured, "stop_latency_p50_ms": float(np.percentile(a, 50)),
            "stop_latency_p99_ms": float(np.percentile(a, 99)), "stop_latency_max_ms": float(np.max(a))}


def _unmeasured(lat: dict) -> str:
    u = lat["unmeasured"]
    return f"; {len(u)} stopped before the spike ({', '.join(u)}: the machine stalled)" if u else ""


def _as_another_process() -> None:
    """In the busy-core process before it starts: the normal scheduler and every CPU. Inherited
    from a bench under ``--rt-priority`` and ``--pin-cpu``, it would be a SCHED_FIFO loop on the
    bridge's own CPU, which never lets the bench run again (FIFO does not share a CPU between
    equals)."""
    if hasattr(os, "sched_setscheduler"):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    os.sched_setaffinity(0, range(os.cpu_count() or 1))


def _start_busy_core():
    """Another process that keeps one core busy (a Python loop that never sleeps), on the normal
    scheduler, free to run on any CPU (:func:`_as_another_process`)."""
    import subprocess

    return subprocess.Popen([sys.executable, "-c", "while True: pass"], preexec_fn=_as_another_process)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hw_bridge.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="franka_panda")
    ap.add_argument("--skill", default="push_pos_x")
    ap.add_argument("--seconds", type=float, default=10.0, help="streaming time per rate, s (default 10)")
    ap.add_argument("--trials", type=int, default=30, help="stop-latency trials (default 30)")
    ap.add_argument("--repeats", type=int, default=1, metavar="N",
                    help="run the streaming rows N times and report every run and the spread (default 1)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rt-priority", type=int, default=0, metavar="P",
                    help="run under SCHED_FIFO priority P (1..99; its threads inherit it); 0 = the normal scheduler")
    ap.add_argument("--pin-cpu", type=int, default=None, metavar="CPU",
                    help="pin the bridge's process to this CPU (its child processes keep every CPU unless --device-cpus); "
                         "default: unpinned")
    ap.add_argument("--devices", choices=("process", "thread"), default="process",
                    help="where the simulated devices run: their own process (default; as real devices, they do "
                         "not share the bridge's interpreter) or threads of the bridge's process (as before issue "
                         "17); the Dynamixel row always runs them in threads (its fake serial port stays in-process)")
    ap.add_argument("--dynamixel-worker", choices=[w.value for w in DynamixelWorker], default="process",
                    help="where the Dynamixel utensil's write-and-read cycle runs in the FLAIR rows: a process "
                         "of its own (default) or a thread of the bridge's process (as before)")
    ap.add_argument("--device-cpus", metavar="LIST",
                    help="CPUs of the bridge's child processes (simulated devices, Dynamixel worker), e.g. 0 or 0-1; "
                         "with --pin-cpu, the other core keeps them off the bridge's (default: every CPU)")
    ap.add_argument("--device-nice", type=int, default=0, metavar="N",
                    help="niceness of the bridge's child processes, 0..19: above 0 they yield the CPU to the bridge "
                         "(default 0)")
    ap.add_argument("--busy-core", action="store_true",
                    help="keep one core busy with another process (a spinning loop) while streaming")
    ap.add_argument("--busy-wait", action="store_true",
                    help="the bridge spins through its sleeps and waits instead of blocking (its core never idles; "
                         "it takes the whole core: pair it with --pin-cpu and --device-cpus); normal scheduler "
                         "only, not with --rt-priority")
    ap.add_argument("--json", action="store_true", help="print JSON instead of the table")
    a = ap.parse_args(argv)
    if a.repeats < 1:
        ap.error(f"--repeats {a.repeats}: must be >= 1")
    if a.busy_wait and a.rt_priority:
        ap.error("--busy-wait with --rt-priority: a real-time thread that never blocks starves the kernel's per-CPU "
                 "work on its core; choose one")
    if a.busy_wait and a.pin_cpu is None:
        print("--busy-wait without --pin-cpu: the spinning bridge competes with its own devices for the cores",
              file=sys.stderr)
    try:
        placement = ChildPlacement(parse_cpus(a.device_cpus) if a.device_cpus else None, a.device_nice)
    except ConfigError as e:
        ap.error(f"--device-cpus/--device-nice: {e}")
    sched = "SCHED_OTHER"
    if a.rt_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(a.rt_priority))
            sched = f"SCHED_FIFO {a.rt_priority}"
        except (PermissionError, OSError, AttributeError) as e:
            print(f"cannot use SCHED_FIFO ({e}); running on the normal scheduler", file=sys.stderr)
    pinned = "unpinned"
    if a.pin_cpu is not None:
        try:
            pin_to_cpu(a.pin_cpu)
            pinned = f"CPU {a.pin_cpu}"
        except ConfigError as e:
            ap.error(f"--pin-cpu {a.pin_cpu}: {e}")
    # Four threads hand each cycle's frames to each other (control, Notifier, simulated devices);
    # CPython's default 5 ms GIL switch interval would let one of them sit on the GIL for a
    # whole cycle.
    sys.setswitchinterval(2e-4)
    robot, plan, rep = prepare(a.robot, a.skill)
    if not rep.feasible:
        print(f"{a.skill} is not feasible on {a.robot}: {rep.reasons[0]}", file=sys.stderr)
        return 1
    traj = rep.trajectory
    dev = a.devices
    dxl = DynamixelWorker(a.dynamixel_worker)
    repeats = []
    # every row and trial on the same devices' layout and clock
    where = {"devices": dev, "placement": placement, "busy_wait": a.busy_wait}

    def stream(rate_hz: float, **row) -> dict:
        return _stream(robot, plan, traj, rate_hz, a.seconds, **row, **where)

    def latency(**pair) -> dict:
        return _latency(robot, plan, traj, a.trials, a.seed, **pair, **where)

    hog = _start_busy_core() if a.busy_core else None
    try:
        for i in range(a.repeats):
            rows = [stream(1000.0), stream(500.0), stream(500.0, log=True), stream(500.0, ft=FtBackend.NETFT),
                    stream(500.0, ft=FtBackend.NETFT, utensil=UtensilBackend.DYNAMIXEL, dxl_worker=dxl)]
            for r in rows:
                r["repeat"] = i
            repeats.append(rows)
        lat = latency()
        lat_netft = latency(ft=FtBackend.NETFT)
        lat_flair = latency(ft=FtBackend.NETFT, utensil=UtensilBackend.DYNAMIXEL, dxl_worker=dxl)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    rows = repeats[0]
    # the spread of each row over the repeats: one lucky run is not the figure
    spread = [{"rate_hz": r["rate_hz"], "ft": r["ft"], "utensil": r["utensil"], "session_log": r["session_log"],
               "jitter_p99_us": sorted(rr[j]["jitter_p99_us"] for rr in repeats),
               "deadline_misses": sorted(rr[j]["deadline_misses"] for rr in repeats),
               "safety_stops": sum(bool(rr[j]["safety_stops"]) for rr in repeats)} for j, r in enumerate(rows)]
    out = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} "
                      f"{platform.python_version()}, load avg {os.getloadavg()[0]:.1f} at start",
           "scheduler": sched, "pinned": pinned, "busy_wait": a.busy_wait, "devices": dev, "busy_core": a.busy_core,
           "device_cpus": list(placement.cpus) if placement.cpus is not None else "all", "device_nice": placement.nice,
           "streaming": rows, "repeats": repeats, "spread": spread,
           "dynamixel_worker": dxl.value,
           "stop_latency": lat, "stop_latency_netft": lat_netft, "stop_latency_flair": lat_flair,
           # every device pair's stop: the slowest p99 is judged (a NaN, no trial measured, fails)
           "targets": judge(repeats, max((x["stop_latency_p99_ms"] for x in (lat, lat_netft, lat_flair)),
                                         key=lambda v: math.inf if math.isnan(v) else v), a.busy_core)}
    out["meets_targets"] = all(out["targets"].values())
    if a.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"hw_bridge benchmark on {out['machine']}, {sched}, {pinned}{', busy-waiting' if a.busy_wait else ''}, "
          f"devices in {dev}s "
          f"(CPUs {out['device_cpus']}, nice {placement.nice}), "
          f"Dynamixel worker in a {dxl.value}"
          f"{', one core kept busy' if a.busy_core else ''} ({a.robot}, {a.skill}, simulated devices, virtual CAN)")
    print(f"{'rate':>8} {'F/T':>7} {'utensil':>9} {'devices':>8} {'log':>4} {'cycles':>7} {'jitter p50':>11} {'p99':>9} {'max':>9} "
          f"{'busy p99':>9} {'work p99':>9} {'misses':>7} {'steal':>6}")
    for r in (r for rr in repeats for r in rr):
        print(f"{r['rate_hz']:6.0f}Hz {r['ft']:>7} {r['utensil']:>9} {r['devices']:>8} {'yes' if r['session_log'] else 'no':>4} {r['cycles']:7d} "
              f"{r['jitter_p50_us']:9.1f}us {r['jitter_p99_us']:7.1f}us "
              f"{r['jitter_max_us']:7.0f}us {r['busy_p99_us']:7.0f}us {r['work_p99_us']:7.0f}us {r['deadline_misses']:7d} "
              + (f"{r['steal_pct']:5.1f}%" if r["steal_pct"] is not None else "    ? ")
              + (f"  stopped: {r['safety_stops'][0]['cause']} ({r['safety_stops'][0]['detail']})" if r["safety_stops"] else ""))
    print("where a cycle's time goes (p50 / p99 us per stage; ft_wait is the device's reply time):")
    for r in (r for rr in repeats for r in rr):
        print(f"{r['rate_hz']:6.0f}Hz {r['ft']:>7} {r['utensil']:>9} {'yes' if r['session_log'] else 'no':>4}  "
              + "  ".join(f"{name} {r['stage_p50_us'][name]:.0f}/{r['stage_p99_us'][name]:.0f}" for name in r["stage_p50_us"]))
    if a.repeats > 1:
        for sp in spread:
            print(f"spread over {a.repeats} runs, {sp['rate_hz']:.0f} Hz {sp['ft']} {sp['utensil']}"
                  f"{' log' if sp['session_log'] else ''}: "
                  f"p99 jitter {', '.join(f'{v:.0f}' for v in sp['jitter_p99_us'])} us; deadline misses "
                  f"{', '.join(str(v) for v in sp['deadline_misses'])}; {sp['safety_stops']} run(s) ended in a safety stop")
    print(f"stop latency (F/T frame over the limit -> STOP frame), {lat['measured']}/{lat['trials']} trials: "
          f"p50 {lat['stop_latency_p50_ms']:.3f} ms, p99 {lat['stop_latency_p99_ms']:.3f} ms, "
          f"max {lat['stop_latency_max_ms']:.3f} ms" + _unmeasured(lat))
    ln = lat_netft
    print(f"stop latency, Net F/T (record over the limit received -> STOP frame), {ln['measured']}/{ln['trials']} trials: "
          f"p50 {ln['stop_latency_p50_ms']:.3f} ms, p99 {ln['stop_latency_p99_ms']:.3f} ms, "
          f"max {ln['stop_latency_max_ms']:.3f} ms" + _unmeasured(ln))
    lf = lat_flair
    print(f"stop latency, Net F/T and Dynamixel utensil ({dxl.value} worker), {lf['measured']}/{lf['trials']} trials: "
          f"p50 {lf['stop_latency_p50_ms']:.3f} ms, p99 {lf['stop_latency_p99_ms']:.3f} ms, "
          f"max {lf['stop_latency_max_ms']:.3f} ms" + _unmeasured(lf))
    print("targets (issue 17): " + ", ".join(f"{k} {'met' if v else 'NOT met'}" for k, v in out["targets"].items())
          + f" -> {'all met' if out['meets_targets'] else 'NOT all met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
