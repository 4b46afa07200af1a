"""``--record FILE.rrd`` and ``--record-rate HZ``: the options every recording command shares."""
from __future__ import annotations

import argparse
from pathlib import Path

from ..cli import UsageError
from ..recording import DEFAULT_RATE_HZ, INSTALL_HINT, Recorder, RecordingUnavailable, RecordOptions


def add(p: argparse.ArgumentParser, what: str, default_rate_hz: float = DEFAULT_RATE_HZ) -> None:
    """Add the two options to a command's parser; ``what`` says what the recording holds."""
    p.add_argument("--record", metavar="FILE.rrd",
                   help=f"write a Rerun recording of {what} (open it with `rerun FILE.rrd`; needs the "
                        f"optional extra: {INSTALL_HINT})")
    p.add_argument("--record-rate", type=float, default=default_rate_hz, metavar="HZ",
                   help=f"the most frames per second of the recorded clock (default {default_rate_hz:g})")


def open_recorder(args: argparse.Namespace) -> Recorder | None:
    """The recorder ``--record`` asks for, or None; a bad option or a missing Rerun is a usage
    error (exit 2), raised before any long work starts."""
    if not getattr(args, "record", None):
        return None
    try:
        options = RecordOptions(Path(args.record), float(args.record_rate))
    except ValueError as e:
        raise UsageError(f"--record / --record-rate: {e}") from None
    try:
        return Recorder(options)
    except RecordingUnavailable as e:
        raise UsageError(str(e)) from None
