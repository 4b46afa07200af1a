"""``repeat-feeding replay``: re-run the stop logic on a recorded hardware-bridge session."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..cli import UsageError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay", help="re-run the bridge's stop logic on a recorded session log",
        description=("Read a session directory written by the hardware bridge (session.json, cycles.jsonl, "
                     "can.asc), re-run the stop monitor on every recorded cycle and compare its decisions "
                     "with the recorded ones. LOG may also be the --log-dir of a hil run with several "
                     "runs (runs/a holding nominal/, drop/, ...): each is replayed. Exit code 0 = the same "
                     "decisions at the same cycles, 1 = a difference, 2 = not a session log."),
        epilog=("examples:\n"
                "  repeat-feeding hil --robot franka_panda --skill push_pos_x --log-dir runs/a\n"
                "  repeat-feeding replay runs/a/nominal\n"
                "  repeat-feeding hil --robot franka_panda --skill push_pos_x --faults drop,delay --log-dir runs/b\n"
                "  repeat-feeding replay runs/b          # every run in it (runs/b/drop, runs/b/delay)"),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", metavar="LOG", help="session log directory")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hw_bridge.errors import LogFormatError
    from hw_bridge.records import HEADER_FILE
    from hw_bridge.replay import replay

    path = Path(args.log)
    runs = [path]
    if path.is_dir() and not (path / HEADER_FILE).is_file():
        found = sorted(p for p in path.iterdir() if (p / HEADER_FILE).is_file())
        if found:  # the --log-dir of a hil run: one session per run
            runs = found
    reports = []
    for run_dir in runs:
        try:
            reports.append((run_dir, replay(run_dir)))
        except LogFormatError as e:
            raise UsageError(str(e)) from None
    if args.json:
        out = [dict(rep.to_dict(), log=str(d)) for d, rep in reports]
        print(json.dumps(out[0] if len(out) == 1 and runs == [path] else out, indent=1))
    else:
        for d, rep in reports:
            print(f"replayed {rep.cycles} cycles of {d}" + (" (unfinished session)" if rep.crashed else ""))
            for k, kind, cause in rep.decisions:
                print(f"  cycle {k:6d}: {kind}" + (f" ({cause})" if cause != "none" else ""))
            whole = "every reading the bridge used is there" if rep.ft_log_complete else "READINGS MISSING"
            if rep.ft_link == "ati_can":
                print(f"CAN log: {rep.can_frames} frames, {rep.ft_readings_in_log} F/T readings ({whole})")
            elif rep.ft_log_complete is None:
                print(f"CAN log: {rep.can_frames} frames; no log of the {rep.ft_link} F/T's datagrams (a session "
                      "written before they were logged): its readings are checked only through the recorded cycles")
            else:
                print(f"CAN log: {rep.can_frames} frames; Net F/T log: {rep.netft_datagrams} datagrams, "
                      f"{rep.ft_readings_in_log} F/T readings ({whole})")
            print("same decisions at the same cycles" if rep.same else f"{len(rep.mismatches)} cycles DIFFER, first: {rep.mismatches[0]}")
        if len(reports) > 1:
            ok = sum(rep.same and rep.ft_log_complete is not False for _, rep in reports)
            print(f"{ok}/{len(reports)} runs replayed with the same decisions and a complete F/T log")
    return 0 if all(rep.same and rep.ft_log_complete is not False for _, rep in reports) else 1
