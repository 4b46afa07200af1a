"""Perception on real RGB-D frames, scored against hand-drawn annotations.

    python -m perception.bench --real tests/data/real_plates            # a table
    python -m perception.bench --real DIR --json --pictures out/        # JSON; an overlay per frame

A folder holds ``<name>_rgb.jpg|png`` and ``<name>_depth.png`` (16-bit, millimetres, aligned to
colour), ``annotations.json`` in the format of ``tests/data/real_plates`` (per frame: ``plates``
with ``center`` [u, v] and ``semi_axes`` [a_u, a_v] px of each plate's outline, ``items`` with a
``bbox`` [u0, v0, u1, v1] and a ``center`` point, ``not_food`` boxes named for what they are)
and the colour intrinsics in ``camera.json`` (or ``--camera FILE``). No camera pose is read:
the plate frame comes from the depth.

Per frame, and over the folder:
- item recall: annotated items found by exactly one instance each. An instance is a candidate
  for an item when the item's centre point lies in its mask, or when their boxes overlap with
  IoU >= :data:`BOX_IOU`; candidates are paired one to one, best box IoU first.
- spurious instances: those paired with no item, counted on the fork (their centre in a
  ``not_food`` box whose name says fork), off the plate (centre outside every plate outline),
  and on the plate; instances on a plate annotated empty are counted apart.
- plate centre error: the centre of the first annotated outline, as a circle in the estimated
  plate frame (the outline back-projected onto the plane at the height of the edge found),
  against the frame's origin, mm.

Targets (issue 15): recall >= 0.85, at most 1 spurious instance per frame, none on the fork,
none on an empty plate, plate centre within 10 mm. Exit code 0 when all are met, 1 otherwise.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

TARGETS = {"recall": 0.85, "spurious_per_frame": 1.0, "on_fork": 0, "on_empty_plate": 0, "centre_mm": 10.0}
#: An instance and an item whose boxes overlap this much (IoU) are candidates for each other.
BOX_IOU = 0.3


class AnnotationError(ValueError):
    """An annotation file or folder that cannot be scored (the message names the file and key)."""


@dataclass(frozen=True)
class PlateOutline:
    center_px: tuple[float, float]
    semi_axes_px: tuple[float, float]
    has_food: bool


@dataclass(frozen=True)
class AnnotatedItem:
    name: str
    bbox_px: tuple[float, float, float, float]
    center_px: tuple[float, float]


@dataclass(frozen=True)
class RealFrame:
    """One annotated frame: files, plate outlines, items, and boxes that are no food."""

    name: str
    rgb_path: Path
    depth_path: Path
    plates: tuple[PlateOutline, ...]
    items: tuple[AnnotatedItem, ...]
    not_food: tuple[tuple[str, tuple[float, float, float, float]], ...]


def _box(path: Path, where: str, v) -> tuple[float, float, float, float]:
    if not (isinstance(v, list) and len(v) == 4 and all(isinstance(x, (int, float)) for x in v)):
        raise AnnotationError(f"{path}: {where}: bbox = {v!r}; allowed: [u0, v0, u1, v1] in px")
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]))


def _pair(path: Path, where: str, key: str, v) -> tuple[float, float]:
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(x, (int, float)) for x in v)):
        raise AnnotationError(f"{path}: {where}: {key} = {v!r}; allowed: [u, v] in px")
    return (float(v[0]), float(v[1]))


def load_frames(folder: str | Path) -> list[RealFrame]:
    """The annotated frames of a folder (see the module docstring for the layout).

    Raises:
        AnnotationError: no annotations.json, an entry without its images, or a malformed key.
    """
    d = Path(folder)
    path = d / "annotations.json"
    if not path.is_file():
        raise AnnotationError(f"{path}: no such file (a folder of annotated frames holds annotations.json)")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise AnnotationError(f"{path}: cannot parse: {e}") from None
    if not isinstance(data, dict) or not data:
        raise AnnotationError(f"{path}: expected an object of frames by name")
    frames = []
    for name, a in sorted(data.items()):
        rgb = next((d / f"{name}_rgb{ext}" for ext in (".jpg", ".png") if (d / f"{name}_rgb{ext}").is_file()), None)
        depth = d / f"{name}_depth.png"
        if rgb is None or not depth.is_file():
            raise AnnotationError(f"{path}: frame {name!r}: missing {name}_rgb.jpg|png or {name}_depth.png in {d}")
        if not isinstance(a, dict) or "plates" not in a or "items" not in a:
            raise AnnotationError(f"{path}: frame {name!r}: needs 'plates' and 'items'")
        plates = tuple(PlateOutline(_pair(path, f"{name}.plates[{i}]", "center", p.get("center")),
                                    _pair(path, f"{name}.plates[{i}]", "semi_axes", p.get("semi_axes")),
                                    bool(p.get("has_food", True))) for i, p in enumerate(a["plates"]))
        items = tuple(AnnotatedItem(str(it.get("name", "")), _box(path, f"{name}.items[{i}]", it.get("bbox")),
                                    _pair(path, f"{name}.items[{i}]", "center", it.get("center")))
                      for i, it in enumerate(a["items"]))
        nf = tuple((str(b.get("name", "")), _box(path, f"{name}.not_food[{i}]", b.get("bbox")))
                   for i, b in enumerate(a.get("not_food", [])))
        frames.append(RealFrame(name, rgb, depth, plates, items, nf))
    return frames


def _in_box(u: float, v: float, b) -> bool:
    return b[0] <= u <= b[2] and b[1] <= v <= b[3]


def _box_iou(a, b) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def _in_outline(u: float, v: float, p: PlateOutline) -> bool:
    return ((u - p.center_px[0]) / p.semi_axes_px[0]) ** 2 + ((v - p.center_px[1]) / p.semi_axes_px[1]) ** 2 <= 1.0


def plate_centre_error_m(outline: PlateOutline, T_plate_camera: np.ndarray, K: np.ndarray,
                         height_m: float = 0.0) -> float:
    """Distance from the plate frame's z axis to the centre of a drawn outline, m.

    The outline (an ellipse in the image) is sampled, its points' rays are cut with the plane
    z = ``height_m`` of the plate frame (the height of the plate's edge), and a circle is fitted
    to them: its centre is where the drawn plate's centre is (a plate's outline seen at a tilt is
    an ellipse whose image centre is not its centre's image).
    """
    th = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)
    u = outline.center_px[0] + outline.semi_axes_px[0] * np.cos(th)
    v = outline.center_px[1] + outline.semi_axes_px[1] * np.sin(th)
    rays_c = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], 1)
    T = np.asarray(T_plate_camera, dtype=float)
    rays = rays_c @ T[:3, :3].T
    o = T[:3, 3]
    s = (height_m - o[2]) / rays[:, 2]
    xy = (o + s[:, None] * rays)[:, :2]
    A = np.c_[2 * xy, np.ones(len(xy))]
    c = np.linalg.lstsq(A, (xy**2).sum(1), rcond=None)[0][:2]
    return float(math.hypot(c[0], c[1]))


def score_frame(frame: RealFrame, K: np.ndarray, segmenter=None) -> dict:
    """Metrics of one frame: the plate frame from its depth, then ``segmenter(obs)``
    (default :func:`perception.segment`) scored against the annotations."""
    import cv2

    from .errors import PlateNotFoundError
    from .observation import Observation, load_depth, load_rgb
    from .segment import segment

    seg = segmenter or segment
    rgb, depth = load_rgb(frame.rgb_path), load_depth(frame.depth_path)
    t0 = time.perf_counter()
    try:
        obs = Observation(rgb, depth, K)
    except PlateNotFoundError as e:
        return {"name": frame.name, "error": str(e), "items": len(frame.items), "found": 0, "spurious": 0,
                "on_fork": 0, "off_plate": 0, "on_plate": 0, "on_empty_plate": 0, "centre_mm": None, "instances": []}
    t1 = time.perf_counter()
    inst = seg(obs)
    t2 = time.perf_counter()
    est = obs.plate_frame
    boxes, cents = [], []
    for i in inst:
        ys, xs = np.nonzero(i.mask)
        boxes.append((float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)))
        m = cv2.moments(i.mask.astype(np.uint8))
        cents.append((m["m10"] / max(m["m00"], 1), m["m01"] / max(m["m00"], 1)))
    cand = []
    for t, it in enumerate(frame.items):
        cu, cv = int(round(it.center_px[0])), int(round(it.center_px[1]))
        for p, i in enumerate(inst):
            iou = _box_iou(it.bbox_px, boxes[p])
            hit = 0 <= cv < i.mask.shape[0] and 0 <= cu < i.mask.shape[1] and bool(i.mask[cv, cu])
            if hit or iou >= BOX_IOU:
                cand.append((iou + (1.0 if hit else 0.0), t, p))
    cand.sort(reverse=True)
    used_t: set[int] = set()
    used_p: set[int] = set()
    for _, t, p in cand:
        if t not in used_t and p not in used_p:
            used_t.add(t)
            used_p.add(p)
    forks = [b for n, b in frame.not_food if "fork" in n.lower()]
    empty = bool(frame.plates) and not frame.items and not any(p.has_food for p in frame.plates)
    rows = []
    counts = {"on_fork": 0, "off_plate": 0, "on_plate": 0, "on_empty_plate": 0}
    for p, i in enumerate(inst):
        u, v = cents[p]
        where = "item"
        if p not in used_p:
            if any(_in_box(u, v, b) for b in forks):
                where = "on_fork"
            elif not any(_in_outline(u, v, pl) for pl in frame.plates):
                where = "off_plate"
            else:
                where = "on_empty_plate" if empty else "on_plate"
            counts[where] += 1
        rows.append({"label": i.label, "area_px": i.area_px, "centre_px": [round(u), round(v)], "where": where})
    centre = None
    if frame.plates and est is not None:
        centre = 1000 * plate_centre_error_m(frame.plates[0], np.asarray(obs.camera_pose), K, est.outline_height_m)
    return {"name": frame.name, "items": len(frame.items), "found": len(used_t),
            "spurious": sum(counts.values()), **counts, "centre_mm": centre,
            "pose_confidence": None if est is None else round(float(est.confidence), 3),
            "time_pose_s": t1 - t0, "time_segment_s": t2 - t1, "instances": rows, "_obs": obs, "_inst": inst}


def summarize(frames: list[dict]) -> dict:
    """Totals over the frames and whether each target is met."""
    items = sum(f["items"] for f in frames)
    found = sum(f["found"] for f in frames)
    n = max(len(frames), 1)
    centres = [f["centre_mm"] for f in frames if f["centre_mm"] is not None]
    s = {"frames": len(frames), "items": items, "found": found, "recall": found / items if items else 1.0,
         "spurious_per_frame": sum(f["spurious"] for f in frames) / n,
         "on_fork": sum(f["on_fork"] for f in frames), "off_plate": sum(f["off_plate"] for f in frames),
         "on_plate": sum(f["on_plate"] for f in frames), "on_empty_plate": sum(f["on_empty_plate"] for f in frames),
         "centre_mm": max(centres) if centres else None, "centre_mm_mean": float(np.mean(centres)) if centres else None,
         "pose_failures": sum(1 for f in frames if f.get("error")),
         "time_s": float(np.mean([f.get("time_pose_s", 0) + f.get("time_segment_s", 0) for f in frames]))}
    s["met"] = {
        "recall": s["recall"] >= TARGETS["recall"],
        "spurious_per_frame": s["spurious_per_frame"] <= TARGETS["spurious_per_frame"],
        "on_fork": s["on_fork"] <= TARGETS["on_fork"],
        "on_empty_plate": s["on_empty_plate"] <= TARGETS["on_empty_plate"],
        "centre_mm": s["centre_mm"] is not None and s["centre_mm"] <= TARGETS["centre_mm"] and not s["pose_failures"],
    }
    return s


def table(frames: list[dict], s: dict) -> str:
    lines = ["| frame | items | found | spurious (fork / off plate / on plate / empty plate) | plate centre mm | pose conf |",
             "|---|---|---|---|---|---|"]
    for f in frames:
        c = "no plate: " + f["error"] if f.get("error") else f"{f['centre_mm']:.1f}"
        lines.append(f"| {f['name']} | {f['items']} | {f['found']} | {f['spurious']} ({f['on_fork']} / {f['off_plate']} / "
                     f"{f['on_plate']} / {f['on_empty_plate']}) | {c} | {f.get('pose_confidence')} |")
    ok = lambda k: "met" if s["met"][k] else "NOT met"  # noqa: E731
    lines += ["", f"recall {s['recall']:.2f} ({s['found']}/{s['items']}; target >= {TARGETS['recall']}: {ok('recall')}), "
              f"spurious {s['spurious_per_frame']:.1f} per frame (<= 1: {ok('spurious_per_frame')}), "
              f"on the fork {s['on_fork']} ({ok('on_fork')}), on an empty plate {s['on_empty_plate']} ({ok('on_empty_plate')}), "
              f"plate centre worst {s['centre_mm'] if s['centre_mm'] is None else round(s['centre_mm'], 1)} mm "
              f"(<= 10: {ok('centre_mm')}); {s['time_s']:.2f} s per frame (pose + segment)"]
    return "\n".join(lines)


#: Fill colours (BGR) of the instances paired with an item in :func:`picture`: no red, which marks
#: the spurious ones.
_OVERLAY_BGR = ((60, 200, 60), (230, 160, 40), (40, 200, 230), (200, 80, 200), (160, 230, 120), (230, 230, 80))


def picture(f: dict, frame: RealFrame, path: Path) -> None:
    """An overlay: annotated items (green boxes), plate outlines (blue), fork (red box), the
    instances found (each filled in a colour of its own and outlined in white, so a merge or a
    split shows; spurious ones in red), labelled, and the estimated plate edge (yellow)."""
    import cv2

    from .observation import load_rgb

    obs, inst = f.get("_obs"), f.get("_inst", [])
    img = np.ascontiguousarray(load_rgb(frame.rgb_path)[..., ::-1])
    if obs is not None:
        over = img.copy()
        for k, (i, row) in enumerate(zip(inst, f["instances"], strict=True)):
            over[i.mask] = _OVERLAY_BGR[k % len(_OVERLAY_BGR)] if row["where"] == "item" else (40, 40, 230)
        img = cv2.addWeighted(over, 0.45, img, 0.55, 0)
        for i, row in zip(inst, f["instances"], strict=True):
            cs, _ = cv2.findContours(i.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(img, cs, -1, (255, 255, 255), 1)
            cv2.putText(img, i.label[:10], tuple(row["centre_px"]), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1)
        est = obs.plate_frame
        assert est is not None  # the bench gives no pose: it was estimated
        Ti = np.linalg.inv(np.asarray(obs.camera_pose))
        th = np.linspace(0, 2 * np.pi, 120)
        P = np.stack([est.radius_m * np.cos(th), est.radius_m * np.sin(th), np.full_like(th, est.outline_height_m), np.ones_like(th)])
        C = (Ti @ P)[:3]
        uv = (obs.K @ C)[:2] / C[2]
        cv2.polylines(img, [uv.T.astype(np.int32).reshape(-1, 1, 2)], True, (0, 220, 255), 2)
    for it in frame.items:
        u0, v0, u1, v1 = (int(x) for x in it.bbox_px)
        cv2.rectangle(img, (u0, v0), (u1, v1), (0, 255, 0), 1)
    for p in frame.plates:
        cv2.ellipse(img, (int(p.center_px[0]), int(p.center_px[1])), (int(p.semi_axes_px[0]), int(p.semi_axes_px[1])),
                    0, 0, 360, (255, 120, 0), 1)
    for n, b in frame.not_food:
        if "fork" in n.lower():
            cv2.rectangle(img, (int(b[0]), int(b[1])), (int(b[2]), int(b[3])), (0, 0, 255), 1)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), img)


def run(folder: str | Path, camera: str | Path | None = None, as_json: bool = False,
        pictures: str | Path | None = None) -> int:
    """Score a folder; print a table (or JSON); 0 when every target is met."""
    from .observation import load_intrinsics

    d = Path(folder)
    cam = Path(camera) if camera else d / "camera.json"
    if not cam.is_file():
        raise AnnotationError(f"{cam}: no camera file (the folder's camera.json, or --camera FILE with fx, fy, cx, cy)")
    K, _ = load_intrinsics(cam)
    frames = load_frames(d)
    scored = []
    for fr in frames:
        f = score_frame(fr, K)
        if pictures:
            picture(f, fr, Path(pictures) / f"{fr.name}.png")
        scored.append(f)
    clean = [{k: v for k, v in f.items() if not k.startswith("_")} for f in scored]
    s = summarize(clean)
    print(json.dumps({"frames": clean, "summary": s}, indent=1) if as_json else table(clean, s))
    return 0 if all(s["met"].values()) else 1
