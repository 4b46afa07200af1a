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
from collections.abc import Iterable
from multiprocessing.context import ForkServerContext

_PRELOAD: set[str] = {"hw_bridge.dxl_process", "hw_bridge.dxl_utensil"}


def forkserver_context(preload: Iterable[str] = ()) -> ForkServerContext:
    """The fork-server context, with ``preload`` (module names) added to what its server imports
    when it starts."""
    _PRELOAD.update(preload)
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(sorted(_PRELOAD))
    return ctx
