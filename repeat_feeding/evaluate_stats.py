"""Statistics of an evaluation a reader can trust: per food and per plate level, the baseline's and
REPeat's mean predicted success with 95 % intervals from a bootstrap over plates, and how many
plates gained, lost or stayed the same, and why.

A plate is the unit of resampling: its items share one scene (a crowded plate's items are harder
together), so resampling items would understate the spread.
"""
from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from skills import FOOD_CLASSES

#: Bootstrap resamples and their seed (the intervals are the same on every run).
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
#: A plate whose summed predicted success moves by less than this gained or lost nothing.
UNCHANGED_TOL = 1e-6
#: Plate levels, in order (perception.synthetic.LEVELS; "fixed" names no level).
LEVEL_ORDER = ("simple", "medium", "hard")


@dataclass(frozen=True)
class GroupScore:
    """One row of ``evaluation.csv``: a food class, a plate level ("level:hard") or "overall".

    Attributes:
        group: the food class, ``level:<level>`` or ``overall``.
        items, plates: how many items, and on how many plates.
        baseline, repeat: mean predicted success of the final acquisition.
        baseline_ci, repeat_ci, gain_ci: (low, high) 95 % bootstrap intervals over plates of the
            two means and of their difference (REPeat - baseline).
    """

    group: str
    items: int
    plates: int
    baseline: float
    repeat: float
    baseline_ci: tuple[float, float]
    repeat_ci: tuple[float, float]
    gain_ci: tuple[float, float]

    @property
    def gain(self) -> float:
        return self.repeat - self.baseline


def _bootstrap(by_plate: dict[str, tuple[list[float], list[float]]], rng: np.random.Generator
               ) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """95 % intervals of the item-weighted means (baseline, REPeat, gain), plates resampled."""
    names = sorted(by_plate)
    if len(names) < 2:
        b = float(np.mean(by_plate[names[0]][0]))
        r = float(np.mean(by_plate[names[0]][1]))
        return (b, b), (r, r), (r - b, r - b)
    sums = np.array([[np.sum(by_plate[n][0]), np.sum(by_plate[n][1]), len(by_plate[n][0])] for n in names])
    pick = rng.integers(0, len(names), (BOOTSTRAP_RESAMPLES, len(names)))
    tot = sums[pick].sum(axis=1)  # (B, 3)
    b, r = tot[:, 0] / tot[:, 2], tot[:, 1] / tot[:, 2]

    def ci(v: np.ndarray) -> tuple[float, float]:
        lo, hi = np.percentile(v, [2.5, 97.5])
        return float(lo), float(hi)

    return ci(b), ci(r), ci(r - b)


def group_scores(rows: Sequence[dict]) -> list[GroupScore]:
    """Per food class (in the paper's order), per plate level, and overall, from per-item rows
    (``evaluation_items.csv``: plate, level, food_class, baseline_predicted_success,
    repeat_predicted_success)."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    groups: dict[str, dict[str, tuple[list[float], list[float]]]] = defaultdict(dict)
    for row in rows:
        b, r = float(row["baseline_predicted_success"]), float(row["repeat_predicted_success"])
        keys = [row["food_class"], "overall"]
        if row.get("level") in LEVEL_ORDER:
            keys.append(f"level:{row['level']}")
        for key in keys:
            per = groups[key].setdefault(row["plate"], ([], []))
            per[0].append(b)
            per[1].append(r)
    order = [f for f in FOOD_CLASSES] + ["unknown"] + [f"level:{lv}" for lv in LEVEL_ORDER] + ["overall"]
    out = []
    for key in order:
        if key not in groups:
            continue
        by_plate = groups[key]
        allb = [v for bs, _ in by_plate.values() for v in bs]
        allr = [v for _, rs in by_plate.values() for v in rs]
        bci, rci, gci = _bootstrap(by_plate, rng)
        out.append(GroupScore(key, len(allb), len(by_plate), float(np.mean(allb)), float(np.mean(allr)), bci, rci, gci))
    return out


@dataclass(frozen=True)
class PlateChanges:
    """How many plates REPeat helped, hurt or left as they were, and the items behind it.

    Attributes:
        gained, lost, unchanged: plates whose summed predicted success rose, fell, or did not
            move (within :data:`UNCHANGED_TOL`).
        why: per change ("gained" / "lost"), the count of items by the steps REPeat chose for them
            ("push_pos_x + scoop": 3).
    """

    gained: int
    lost: int
    unchanged: int
    why: dict[str, dict[str, int]]


def plate_changes(rows: Sequence[dict]) -> PlateChanges:
    """The gained / lost / unchanged plates of per-item rows, and the items' steps behind them."""
    plates: dict[str, float] = defaultdict(float)
    for row in rows:
        plates[row["plate"]] += float(row["repeat_predicted_success"]) - float(row["baseline_predicted_success"])
    why: dict[str, dict[str, int]] = {"gained": defaultdict(int), "lost": defaultdict(int)}
    for row in rows:
        d = float(row["repeat_predicted_success"]) - float(row["baseline_predicted_success"])
        if d > UNCHANGED_TOL:
            why["gained"][row["steps"]] += 1
        elif d < -UNCHANGED_TOL:
            why["lost"][row["steps"]] += 1
    gained = sum(v > UNCHANGED_TOL for v in plates.values())
    lost = sum(v < -UNCHANGED_TOL for v in plates.values())
    return PlateChanges(gained, lost, len(plates) - gained - lost,
                        {k: dict(sorted(v.items(), key=lambda kv: -kv[1])) for k, v in why.items()})
