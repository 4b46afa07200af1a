"""Whether a bite attempt succeeded: "the food stayed on the fork for ``hold_s`` (3 s)", which the
bridge reads from the F/T sensor: the food's weight along gravity stays above ``min_load_n``.

The attempts are logged by ``repeat_feeding.trial_logger.TrialLogger`` (the SPANet-soft dataset
belongs to perception, which hw_bridge does not import).
"""
from __future__ import annotations

import numpy as np

from .errors import ConfigError

HOLD_S = 3.0


def on_fork(t_s: np.ndarray, load_n: np.ndarray, min_load_n: float, hold_s: float = HOLD_S) -> bool:
    """True when the load stays >= min_load_n over a contiguous span of at least hold_s.

    Args:
        t_s: (K,) sample times after the extraction, s, increasing.
        load_n: (K,) food weight measured along gravity (tared before the attempt), N.
        min_load_n: the lightest load that counts as food on the fork, N (> 0).
    """
    t, f = np.asarray(t_s, float), np.asarray(load_n, float)
    if t.shape != f.shape or t.ndim != 1:
        raise ConfigError(f"on_fork: t_s and load_n must be (K,) arrays of one length, got {t.shape}, {f.shape}")
    if not min_load_n > 0:
        raise ConfigError(f"on_fork: min_load_n = {min_load_n} must be > 0 N")
    start = None
    for ti, fi in zip(t, f, strict=True):
        if fi >= min_load_n:
            start = ti if start is None else start
            if ti - start >= hold_s:
                return True
        else:
            start = None
    return False
