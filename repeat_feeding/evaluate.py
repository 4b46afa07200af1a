"""REPeat against the baseline without pre-acquisition (the paper's comparison), per food.

The baseline acquires every item directly with the action of highest predicted success; REPeat
runs the full loop. Both are scored by the predicted success of the final acquisition (the
paper scores real attempts; with no robot, prediction is what can be compared).
"""
from __future__ import annotations

import csv
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skills import FOOD_CLASSES

from .pipeline import LoopConfig, PlateResult, run_plate

ALL_PLATES = tuple(f"plate_{i:02d}" for i in range(1, 16))


@dataclass(frozen=True)
class FoodScore:
    food_class: str
    items: int
    baseline: float
    repeat: float


def parse_plates(text: str) -> tuple[str, ...]:
    """"all" or a comma-separated list of plate names."""
    if text == "all":
        return ALL_PLATES
    names = tuple(t.strip() for t in text.split(",") if t.strip())
    bad = [n for n in names if n not in ALL_PLATES]
    if bad or not names:
        raise ValueError(f"--plates {text!r}: unknown plates {bad}; allowed: all, or names plate_01 ... plate_15")
    return names


def score(results: list[PlateResult]) -> list[FoodScore]:
    """Per-food (and overall) mean predicted success of the baseline and of REPeat."""
    base: dict[str, list[float]] = defaultdict(list)
    rep: dict[str, list[float]] = defaultdict(list)
    for res in results:
        for r in res.items:
            base[r.item.food_class].append(r.decision.success_before)
            rep[r.item.food_class].append(r.decision.success_after)
    scores = [FoodScore(f, len(base[f]), float(np.mean(base[f])), float(np.mean(rep[f]))) for f in FOOD_CLASSES if base[f]]
    allb = [v for f in base for v in base[f]]
    if allb:
        allr = [v for f in rep for v in rep[f]]
        scores.append(FoodScore("overall", len(allb), float(np.mean(allb)), float(np.mean(allr))))
    return scores


#: Columns of the per-item table (one row per item, written as each plate finishes).
ITEM_COLUMNS = ("plate", "item", "food_class", "environment", "bite_sized", "baseline_predicted_success",
                "repeat_predicted_success", "steps", "simulated_candidates")


def item_rows(name: str, result: PlateResult) -> list[dict]:
    """One row per item of a plate: its labels, both predictions, REPeat's steps and, when it
    simulated, each candidate's best re-predicted success (or why it was dropped)."""
    rows = []
    for k, r in enumerate(result.items):
        d = r.decision
        cands = "; ".join(f"{c.action} {c.best:.2f}" if c.error is None else f"{c.action} dropped ({c.error})"
                          for c in d.candidates)
        rows.append({
            "plate": name, "item": r.item.item_id if r.item.item_id is not None else k, "food_class": r.item.food_class,
            "environment": r.item.environment, "bite_sized": r.item.bite_sized,
            "baseline_predicted_success": f"{d.success_before:.4f}", "repeat_predicted_success": f"{d.success_after:.4f}",
            "steps": " + ".join(st.skill for st in d.steps), "simulated_candidates": cands,
        })
    return rows


def evaluate(plates, config: LoopConfig, progress=None, items_csv: Path | None = None
             ) -> tuple[list[FoodScore], list[PlateResult]]:
    """Run the loop on each plate (``plates`` may be any iterable, e.g. a progress bar).

    ``items_csv``: a path to write :data:`ITEM_COLUMNS` rows to, flushed after every plate, so an
    interrupted run keeps the plates it finished.
    """
    import perception

    results = []
    f = open(items_csv, "w", newline="") if items_csv is not None else None
    try:
        w = csv.DictWriter(f, fieldnames=ITEM_COLUMNS) if f else None
        if w:
            w.writeheader()
        for name in plates:
            obs, _ = perception.synthetic.load_plate(name)
            res = run_plate(obs, config, progress=progress)
            results.append(res)
            if w is not None and f is not None:
                w.writerows(item_rows(name, res))
                f.flush()
    finally:
        if f:
            f.close()
    return score(results), results


def write_csv(path: Path, scores: list[FoodScore]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["food_class", "items", "baseline_predicted_success", "repeat_predicted_success"])
        for s in scores:
            w.writerow([s.food_class, s.items, f"{s.baseline:.4f}", f"{s.repeat:.4f}"])


def write_chart(path: Path, scores: list[FoodScore]) -> None:
    """A grouped bar chart like the paper's per-food figure (grey: baseline, blue: REPeat)."""
    import cv2

    W, H, top, bottom, left = 120 + 90 * len(scores), 420, 40, 90, 60
    img = np.full((H, W, 3), 255, np.uint8)
    plot_h = H - top - bottom
    for v in (0.0, 0.25, 0.5, 0.75, 1.0):
        y = int(top + plot_h * (1 - v))
        cv2.line(img, (left, y), (W - 20, y), (225, 225, 225), 1)
        cv2.putText(img, f"{v:.2f}", (8, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (80, 80, 80), 1, cv2.LINE_AA)
    for k, s in enumerate(scores):
        x0 = left + 20 + 90 * k
        for j, (v, col) in enumerate(((s.baseline, (170, 170, 170)), (s.repeat, (200, 120, 30)))):
            y = int(top + plot_h * (1 - v))
            cv2.rectangle(img, (x0 + 30 * j, y), (x0 + 30 * j + 26, top + plot_h), col, -1)
        words, lines = s.food_class.split("_"), [""]
        for w_ in words:  # wrap at ~11 characters so that "red velvet cake" is not cut off
            lines[-1:] = [lines[-1], w_] if lines[-1] and len(lines[-1]) + len(w_) >= 11 else [(lines[-1] + " " + w_).strip()]
        for i, line in enumerate(lines):
            cv2.putText(img, line, (x0 - 4, H - bottom + 18 + 14 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1,
                        cv2.LINE_AA)
        cv2.putText(img, f"n={s.items}", (x0 + 6, H - bottom + 22 + 14 * len(lines)), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                    (90, 90, 90), 1, cv2.LINE_AA)
    cv2.putText(img, "predicted bite-acquisition success: baseline (grey) vs REPeat (blue)", (left, 24),
                cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), img)
