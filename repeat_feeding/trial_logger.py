"""Trial logger: each bite attempt (crop, food features, action, outcome) in the SPANet-soft
dataset format, through ``perception.spanet_soft.append_record`` (which owns the format and its
crash safety: atomic image, one fsynced line per record).

It lives here, not in hw_bridge, because it joins the bridge's F/T outcome
(:func:`hw_bridge.food_on_fork.on_fork`) to perception's dataset format: only repeat_feeding
imports both.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hw_bridge.food_on_fork import HOLD_S, on_fork
from perception.spanet_soft import append_record


@dataclass(frozen=True)
class TrialLogger:
    """Appends attempts to a SPANet-soft dataset directory."""

    dataset_dir: Path

    def log(self, crop_rgb: np.ndarray, item, action: str, success: bool) -> dict:
        """One attempt: crop (H, W, 3) uint8, a ``skills.FoodItem``, the acquisition action
        (skewer / scoop / twirl) and whether the food stayed on the fork. Returns the record."""
        return append_record(self.dataset_dir, crop_rgb, item, action, bool(success))

    def log_from_wrench(self, crop_rgb: np.ndarray, item, action: str, t_s: np.ndarray, load_n: np.ndarray,
                        min_load_n: float, hold_s: float = HOLD_S) -> dict:
        """:meth:`log` with the outcome decided by :func:`on_fork` from the F/T load after extraction."""
        return self.log(crop_rgb, item, action, on_fork(t_s, load_n, min_load_n, hold_s))
