"""What a REPeat run leaves behind: plan.json (atomically), pictures, a text summary, and its plan in a recording."""
from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from skills import SkillKind
from skills.files import write_atomic

from .pipeline import PlateResult, chosen_plans, plan_key

if TYPE_CHECKING:
    from .recording import Recorder


def summary_text(result: PlateResult) -> str:
    lines = [f"REPeat plan for robot {result.config.robot} (predictor: {result.predictor}; threshold "
             f"{result.config.threshold:.2f}; quality {result.config.quality})"]
    lines += [f"  note: {m}" for m in result.messages]
    for k, r in enumerate(result.items):
        d = r.decision
        seq = " -> ".join(s.skill for s in d.steps) or "(nothing feasible)"
        lines.append(f"item {k}: {r.item.food_class} ({r.item.environment}, "
                     f"{'bite-sized' if r.item.bite_sized else 'not bite-sized'}): {seq}; "
                     f"predicted success {d.success_before:.2f} -> {d.success_after:.2f}")
        for c in d.candidates:
            val = f"{c.best:.2f} ({c.best_action})" if c.success is not None else f"dropped: {c.error}"
            lines.append(f"    candidate {c.action:11s} {val}  sim {c.sim_time_s:.1f} s")
        for s, why in d.dropped:
            lines.append(f"    dropped {s}: {why}")
        lines += [f"    note: {n}" for n in d.notes]
    lines.append("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in result.timings_s.items()))
    return "\n".join(lines) + "\n"


def record_result(recorder: Recorder, result: PlateResult) -> None:
    """Log a REPeat run's chosen plan (its summary and each step's tip path) into its recording."""
    recorder.plan(summary_text(result).splitlines(), chosen_plans(result))


def _project(obs, pts_plate: np.ndarray) -> np.ndarray:
    """Plate-frame points (N, 3) -> pixels (N, 2) of the observation's camera."""
    T = obs.T_plate_camera
    pc = (pts_plate - T[:3, 3]) @ T[:3, :3]
    z = np.maximum(pc[:, 2], 1e-6)
    return np.column_stack([obs.K[0, 0] * pc[:, 0] / z + obs.K[0, 2], obs.K[1, 1] * pc[:, 1] / z + obs.K[1, 2]])


COLOURS = {SkillKind.PRE_ACQUISITION: (255, 140, 0), SkillKind.ACQUISITION: (40, 200, 60)}


def draw_plan(obs, result: PlateResult) -> np.ndarray:
    """The observation with each item's chosen skills' tip paths drawn (orange: pre-acquisition,
    green: acquisition) and labelled."""
    import cv2

    img = obs.rgb.copy()
    for k, r in enumerate(result.items):
        for s in r.decision.steps:
            after = None
            if s.purpose is SkillKind.ACQUISITION:
                pre = [x.skill for x in r.decision.steps if x.purpose is SkillKind.PRE_ACQUISITION]
                after = pre[0] if pre else None
            plan = r.plans.get(plan_key(s.skill, after))
            if plan is None:
                continue
            pts = np.concatenate([p.tip_pos_m for p in plan.phases if p.contact] or [plan.stacked()["tip_pos_m"]])
            uv = _project(obs, pts).astype(np.int32)
            cv2.polylines(img, [uv.reshape(-1, 1, 2)], False, COLOURS[s.purpose], 2, cv2.LINE_AA)
            cv2.circle(img, tuple(int(v) for v in uv[-1]), 3, COLOURS[s.purpose], -1)
        c = _project(obs, np.array([r.item.centroid_m]))[0].astype(int)
        label = f"{k}: " + " > ".join(s.skill for s in r.decision.steps)
        cv2.putText(img, label, (int(c[0]) - 40, int(c[1]) - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, label, (int(c[0]) - 40, int(c[1]) - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def candidate_panel(obs, r, k: int) -> np.ndarray | None:
    """Before (the observation) and after (each simulated outcome) with its predicted success."""
    import cv2

    tiles = []
    h, w = obs.rgb.shape[:2]
    scale = 240 / h
    size = (int(w * scale), 240)
    before = cv2.resize(obs.rgb, size)
    cv2.putText(before, f"observed: {r.decision.success_before:.2f}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                (255, 255, 255), 1, cv2.LINE_AA)
    tiles.append(before)
    for c in r.decision.candidates:
        o = r.outcomes.get(c.action)
        tile = cv2.resize(o.rgb, size) if o is not None and o.rgb is not None else np.zeros((240, size[0], 3), np.uint8)
        text = f"{c.action}: {c.best:.2f}" if c.success is not None else f"{c.action}: dropped"
        cv2.putText(tile, text, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    if len(tiles) == 1:
        return None
    return np.hstack(tiles)


def write_outputs(out_dir: Path, obs, result: PlateResult) -> list[Path]:
    """plan.json, plan.png, candidates_item<k>.png, summary.txt; returns the files written."""
    import cv2

    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    plan_path = out_dir / "plan.json"
    write_atomic(plan_path, json.dumps(result.to_dict(), indent=1))
    files.append(plan_path)
    img = draw_plan(obs, result)
    p = out_dir / "plan.png"
    cv2.imwrite(str(p), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    files.append(p)
    for k, r in enumerate(result.items):
        panel = candidate_panel(obs, r, k)
        if panel is not None:
            p = out_dir / f"candidates_item{k}.png"
            cv2.imwrite(str(p), cv2.cvtColor(panel, cv2.COLOR_RGB2BGR))
            files.append(p)
    p = out_dir / "summary.txt"
    write_atomic(p, summary_text(result))
    files.append(p)
    return files
