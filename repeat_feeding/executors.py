"""Where the plates of an evaluation run: one after another in this process (``local``), or as
Ray tasks on this machine or a cluster (``ray``, the optional extra ``pip install '.[ray]'``).

A plate is one task: it builds its own observation from its level and seed, runs the REPeat loop
and returns its per-item rows, plain dicts, so a result is small and the same whichever executor
ran it. A task that raises is a failed plate (its error recorded), not a failed run; a Ray task
whose worker dies is retried by Ray (``max_retries``) before it counts as failed.
"""
from __future__ import annotations

import enum
import os
import time
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from .pipeline import LoopConfig


class ExecutorKind(enum.StrEnum):
    LOCAL = "local"
    RAY = "ray"


class ExecutorUnavailable(RuntimeError):
    """The executor's package is not installed, or its cluster cannot be reached (the message
    says how to get it)."""


#: Retries of a Ray task whose worker process died (Ray's ``max_retries``).
RAY_MAX_RETRIES = 2


@dataclass(frozen=True)
class PlateOutcome:
    """What one plate's task returns: its per-item rows (``evaluate.ITEM_COLUMNS``), or the
    error that ended it, and its wall time, s."""

    name: str
    level: str
    seed: int
    rows: tuple[dict, ...] | None
    error: str | None
    seconds: float


@dataclass(frozen=True)
class PlateRecording:
    """Record every plate: ``<folder>/<plate>.rrd`` at ``rate_hz`` (see :mod:`.recording`); on a
    Ray cluster the folder is on the machine that runs the plate."""

    folder: str
    rate_hz: float


def run_plate_task(spec, config: LoopConfig, threads: int | None = None,
                   record: PlateRecording | None = None) -> PlateOutcome:
    """Run one plate (an ``evaluate.PlateSpec``) through the REPeat loop; never raises for the
    plate's own failure (KeyboardInterrupt and SystemExit still end the run).

    Args:
        threads: the simulation's CPU threads in this process (MPM_CPU_THREADS, and torch's),
            or None to leave them as they are; set before the first scene of the process.
        record: write the plate's Rerun recording, or None.
    """
    from .evaluate import item_rows
    from .pipeline import run_plate

    if threads is not None:
        os.environ["MPM_CPU_THREADS"] = str(int(threads))
        import torch

        torch.set_num_threads(int(threads))
    t0 = time.perf_counter()
    try:
        recorder = None
        if record is not None:
            from .recording import Recorder, RecordOptions
            from .report import record_result

            recorder = Recorder(RecordOptions(Path(record.folder) / f"{spec.name}.rrd", record.rate_hz))
        try:
            res = run_plate(spec.observation(), config, recorder=recorder)
            if recorder is not None:
                record_result(recorder, res)
        finally:
            if recorder is not None:
                recorder.close()
        rows = tuple(dict(r, level=spec.level, seed=spec.seed) for r in item_rows(spec.name, res))
        return PlateOutcome(spec.name, spec.level, spec.seed, rows, None, time.perf_counter() - t0)
    except Exception as e:  # a failed plate is recorded, the others go on
        why = f"{type(e).__name__}: {e}"
        tb = traceback.format_exc(limit=3).strip().splitlines()
        return PlateOutcome(spec.name, spec.level, spec.seed, None, why + (f" [{tb[-2].strip()}]" if len(tb) > 1 else ""),
                            time.perf_counter() - t0)


def run_local(specs: Sequence, config: LoopConfig, threads: int | None = None,
              record: PlateRecording | None = None) -> Iterator[PlateOutcome]:
    """The plates one after another in this process, in order."""
    for spec in specs:
        yield run_plate_task(spec, config, threads, record)


def run_ray(specs: Sequence, config: LoopConfig, threads: int | None = None, address: str | None = None,
            num_cpus: int | None = None, task=None, record: PlateRecording | None = None) -> Iterator[PlateOutcome]:
    """The plates as Ray tasks, yielded as they finish.

    Args:
        threads: CPUs each task asks Ray for and the simulation's threads in it (default 1).
        address: a running cluster ("auto", or "HOST:PORT"); None starts a local Ray on this
            machine (``num_cpus`` CPUs, no dashboard), shut down when the iterator ends.
        task: the function each plate runs, ``task(spec, config, threads) -> PlateOutcome``
            (default :func:`run_plate_task`; with ``record``, ``task(spec, config, threads, record)``).
        record: record every plate (see :class:`PlateRecording`).
    Raises:
        ExecutorUnavailable: Ray is not installed, or the cluster cannot be reached.
    """
    try:
        import ray
    except ImportError:
        raise ExecutorUnavailable("--executor ray needs Ray: pip install 'repeat-feeding[ray]' "
                                  "(or pip install -c constraints.txt -e '.[ray]' in a checkout)") from None
    per_task = max(1, int(threads or 1))
    started = False
    if not ray.is_initialized():
        try:
            if address is None:
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, configure_logging=False)
            else:
                ray.init(address=address, log_to_driver=False, configure_logging=False)
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise ExecutorUnavailable(f"cannot reach a Ray cluster at {address!r}: {e}") from None
        started = True
    remote = ray.remote(num_cpus=per_task, max_retries=RAY_MAX_RETRIES, retry_exceptions=False)(task or run_plate_task)
    cfg = ray.put(config)
    extra = (record,) if record is not None else ()
    pending = {remote.remote(spec, cfg, per_task, *extra): spec for spec in specs}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            ref = done[0]
            spec = pending.pop(ref)
            try:
                yield ray.get(ref)
            except (ray.exceptions.RayError, OSError) as e:  # the worker died on every retry
                yield PlateOutcome(spec.name, spec.level, spec.seed, None,
                                   f"{type(e).__name__}: the task's worker died ({RAY_MAX_RETRIES} retries): {e}"[:500], 0.0)
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
