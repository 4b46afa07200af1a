"""Append one crop and its outcome to a dataset: the trial logger's entry point.

The hardware bridge's trial logger calls :func:`append_record` after each attempt, so every
use of the robot grows the training set in the format :mod:`.dataset` reads. Crash safety:
the image is written to a temporary file and renamed into place (a reader never sees half an
image), then the JSON line is appended with one ``write`` to an ``O_APPEND`` file and
fsynced, so a line never points at a missing image and a crash loses at most the last line.
"""
from __future__ import annotations

import json
import os
import time
import uuid
from collections.abc import Mapping
from pathlib import Path

import cv2
import numpy as np

from skills import FoodItem

from .crop import crop_to_uint8
from .dataset import IMAGES_DIR, RECORDS_FILE, SCHEMA_VERSION
from .encoding import ACTIONS
from .errors import DatasetFormatError

__all__ = ["append_record"]


from skills.files import write_atomic as _write_atomic  # noqa: E402  (the project's one crash-safe writer)


def append_record(
    dataset_dir: str | Path,
    crop_rgb: np.ndarray,
    item: FoodItem,
    action: str | None,
    outcome_or_rates: bool | Mapping[str, float],
    *,
    time_unix_s: float | None = None,
) -> dict:
    """Store a crop and append its dataset line.

    Args:
        dataset_dir: dataset directory (created with ``images/`` if missing).
        crop_rgb: the item's crop, (H, W, 3) uint8 RGB or (3, H, W) float in [0, 1]
            (e.g. :func:`crop_item`'s output).
        item: the item; its features and ``to_dict()`` go into the line.
        action: the attempted action (one of ACTIONS) with a bool outcome; None with rates.
        outcome_or_rates: True/False for one attempt, or ``{"skewer": r, "scoop": r,
            "twirl": r}`` empirical rates in [0, 1].
        time_unix_s: timestamp to record (default: now).

    Returns:
        The JSON object written (``image`` relative to ``dataset_dir``).
    """
    if not isinstance(item, FoodItem):
        raise DatasetFormatError(f"item is a {type(item).__name__}, expected skills.FoodItem")
    if isinstance(outcome_or_rates, (bool, np.bool_)):
        if action not in ACTIONS:
            raise DatasetFormatError(f"action = {action!r} with an attempt outcome; allowed: {', '.join(ACTIONS)}")
        result: dict[str, object] = {"attempt": {"action": action, "success": bool(outcome_or_rates)}}
    elif isinstance(outcome_or_rates, Mapping):
        if action is not None:
            raise DatasetFormatError(f"action = {action!r} with a rates mapping: pass action=None (the rates cover every action)")
        if set(outcome_or_rates) != set(ACTIONS):
            raise DatasetFormatError(f"rates keys {sorted(outcome_or_rates)} must be exactly {', '.join(ACTIONS)}")
        rates: dict[str, float] = {}
        for a in ACTIONS:
            v = outcome_or_rates[a]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not 0.0 <= float(v) <= 1.0:
                raise DatasetFormatError(f"rates[{a!r}] = {v!r} must be a number in [0, 1]")
            rates[a] = float(v)
        result = {"success_rates": rates}
    else:
        raise DatasetFormatError(
            f"outcome_or_rates must be a bool (one attempt) or a mapping of rates, got {type(outcome_or_rates).__name__}"
        )
    img = crop_to_uint8(crop_rgb)
    ok, png = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    if not ok:  # pragma: no cover - OpenCV fails only on impossible images
        raise DatasetFormatError("could not encode the crop as PNG")

    root = Path(dataset_dir)
    (root / IMAGES_DIR).mkdir(parents=True, exist_ok=True)
    t = time.time() if time_unix_s is None else float(time_unix_s)
    # Time-ordered and collision-free without scanning the directory (several loggers may write).
    name = f"{time.time_ns()}-{uuid.uuid4().hex[:8]}.png"
    _write_atomic(root / IMAGES_DIR / name, png.tobytes())

    record = {
        "schema_version": SCHEMA_VERSION,
        "image": f"{IMAGES_DIR}/{name}",
        "food_class": item.food_class,
        "environment": item.environment,
        "bite_sized": item.bite_sized,
        "resting": item.resting,
        **result,
        "item": item.to_dict(),
        "time_unix_s": t,
    }
    line = (json.dumps(record, separators=(",", ":")) + "\n").encode("utf-8")
    fd = os.open(root / RECORDS_FILE, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)
    return record
