"""The fork server that the bridge's child processes come from (the simulated devices of a
real-time HIL run, the Dynamixel utensil's worker).

A fork server is a clean process started once: each child is a fork of it, so a child starts in
milliseconds with the modules it needs already imported, and it inherits none of the bridge's
threads or open devices (forking the bridge itself would copy a Taichi or bus thread's locks in
whatever state they were). Every user of it names the modules it preloads; they take effect when
the server starts (at the first child), so they are gathered before that.
"""
from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterable
from dataclasses import dataclass
from multiprocessing.context import ForkServerContext

from .errors import ConfigError

_PRELOAD: set[str] = {"hw_bridge.dxl_process", "hw_bridge.dxl_utensil"}


def forkserver_context(preload: Iterable[str] = ()) -> ForkServerContext:
    """The fork-server context, with ``preload`` (module names) added to what its server imports
    when it starts."""
    _PRELOAD.update(preload)
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(sorted(_PRELOAD))
    return ctx


@dataclass(frozen=True)
class ChildPlacement:
    """Where the bridge's child processes run (the simulated devices, the Dynamixel worker).

    Args:
        cpus: the CPUs a child may use; None: every CPU of the machine, whatever the bridge's own
            pinning (a child of a bridge pinned with ``taskset`` or the bench's ``--pin-cpu`` would
            otherwise inherit its one CPU and take time from it).
        nice: the child's niceness, 0..19: a child above 0 yields the CPU to the bridge when both
            are runnable (the kernel weighs a nice-N task about 1.25**-N of a nice-0 one).

    Raises:
        ConfigError: no CPUs, a CPU this machine does not have, or a niceness outside 0..19.
    """

    cpus: tuple[int, ...] | None = None
    nice: int = 0

    def __post_init__(self) -> None:
        n = os.cpu_count() or 1
        if self.cpus is not None:
            if not self.cpus:
                raise ConfigError("child placement: an empty CPU list (None means every CPU)")
            bad = [c for c in self.cpus if not 0 <= int(c) < n]
            if bad:
                raise ConfigError(f"child placement: CPU(s) {bad} do not exist; this machine has CPUs 0..{n - 1}")
        if not 0 <= int(self.nice) <= 19:
            raise ConfigError(f"child placement: nice {self.nice} is outside 0..19 (a child may only yield)")

    def apply(self) -> None:
        """Place the calling process (a child, first thing after it starts)."""
        os.sched_setaffinity(0, self.cpus if self.cpus is not None else range(os.cpu_count() or 1))
        if self.nice:
            os.nice(int(self.nice))


def pin_to_cpu(cpu: int) -> None:
    """Pin the calling process (the bridge) to one CPU; its children take their own
    :class:`ChildPlacement`.

    Raises:
        ConfigError: the CPU cannot be had here (the message names the ones that can).
    """
    try:
        os.sched_setaffinity(0, {cpu})
    except (OSError, ValueError) as e:
        raise ConfigError(f"cannot pin to it ({e}); this machine has CPUs {sorted(os.sched_getaffinity(0))}") from None


def parse_cpus(text: str) -> tuple[int, ...]:
    """``"0"``, ``"0,2"`` or ``"0-3"`` -> CPU numbers.

    Raises:
        ConfigError: not a list of CPU numbers and ranges.
    """
    cpus: list[int] = []
    try:
        for part in text.split(","):
            lo, dash, hi = part.strip().partition("-")
            first, last = int(lo), int(hi) if dash else int(lo)
            if last < first:
                raise ValueError(part)
            cpus.extend(range(first, last + 1))
    except ValueError:
        raise ConfigError(f"CPU list {text!r}: expected numbers and ranges such as 0 or 0,2 or 1-3") from None
    if not cpus:
        raise ConfigError(f"CPU list {text!r} names no CPU")
    return tuple(sorted(set(cpus)))
