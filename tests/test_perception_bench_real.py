"""Scoring perception on annotated real frames (perception.bench_real, `python -m perception.bench --real`):
the scoring rules on segmenters whose answers are known, and the bench on tests/data/real_plates."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from perception import Instance
from perception.bench import main
from perception.bench_real import AnnotationError, load_frames, score_frame, summarize

REAL = Path(__file__).parent / "data" / "real_plates"
K = np.array([[614.5933, 0, 312.1359], [0, 614.6915, 223.7083], [0, 0, 1.0]])


def _frame(name):
    return next(f for f in load_frames(REAL) if f.name == name)


def _box_mask(b, shape=(480, 640)):
    m = np.zeros(shape, bool)
    m[int(b[1]):int(b[3]), int(b[0]):int(b[2])] = True
    return m


def test_a_segmenter_that_finds_every_item_once_scores_full_recall_and_nothing_spurious():
    fr = _frame("teleoped_above_plate_5")
    f = score_frame(fr, K, segmenter=lambda obs: [Instance(_box_mask(it.bbox_px), "unknown") for it in fr.items])
    assert (f["items"], f["found"], f["spurious"]) == (4, 4, 0)
    assert f["centre_mm"] < 10.0


def test_one_instance_over_two_items_finds_one_and_the_fork_and_the_table_are_spurious():
    fr = _frame("teleoped_above_plate_7")
    a, b = fr.items[0].bbox_px, fr.items[1].bbox_px
    both = _box_mask((min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])))
    fork = next(bx for n, bx in fr.not_food if "fork" in n)
    table = (5, 5, 40, 40)
    f = score_frame(fr, K, segmenter=lambda obs: [Instance(both, "unknown"), Instance(_box_mask(fork), "rice"),
                                                  Instance(_box_mask(table), "oatmeal")])
    assert f["found"] == 1 and f["on_fork"] == 1 and f["off_plate"] == 1 and f["spurious"] == 2
    s = summarize([{k: v for k, v in f.items() if not k.startswith("_")}])
    assert s["recall"] == pytest.approx(1 / 5) and not s["met"]["recall"] and not s["met"]["on_fork"]


def test_anything_on_the_empty_plate_counts_apart():
    fr = _frame("teleoped_above_plate_1")
    assert not fr.items
    centre = _box_mask((320, 180, 360, 220))
    f = score_frame(fr, K, segmenter=lambda obs: [Instance(centre, "rice")])
    assert f["on_empty_plate"] == 1 and f["on_plate"] == 0
    f = score_frame(fr, K, segmenter=lambda obs: [])
    s = summarize([{k: v for k, v in f.items() if not k.startswith("_")}])
    assert s["recall"] == 1.0 and s["spurious_per_frame"] == 0 and all(s["met"].values())


def test_the_bench_on_the_real_frames_reports_every_figure(capsys):
    rc = main(["--real", str(REAL), "--json"])
    out = json.loads(capsys.readouterr().out)
    s = out["summary"]
    assert rc == (0 if all(s["met"].values()) else 1)
    assert s["frames"] == 9 and s["items"] == 40 and s["pose_failures"] == 0
    assert s["met"]["centre_mm"] and s["centre_mm"] <= 10.0  # the plate frame from the depth, on all nine
    assert {"recall", "spurious_per_frame", "on_fork", "off_plate", "on_plate", "on_empty_plate"} <= set(s)
    assert all({"label", "area_px", "centre_px", "where"} <= set(i) for f in out["frames"] for i in f["instances"])


def test_a_bad_annotation_names_the_file_and_the_key(tmp_path, capsys):
    shutil.copy(REAL / "teleoped_above_plate_5_rgb.jpg", tmp_path)
    shutil.copy(REAL / "teleoped_above_plate_5_depth.png", tmp_path)
    shutil.copy(REAL / "camera.json", tmp_path)
    ann = json.loads((REAL / "annotations.json").read_text())["teleoped_above_plate_5"]
    ann["items"][0]["bbox"] = [1, 2, 3]
    (tmp_path / "annotations.json").write_text(json.dumps({"teleoped_above_plate_5": ann}))
    with pytest.raises(AnnotationError, match=r"annotations.json: teleoped_above_plate_5.items\[0\]: bbox = \[1, 2, 3\]"):
        load_frames(tmp_path)
    with pytest.raises(SystemExit):
        main(["--real", str(tmp_path)])
    assert "bbox" in capsys.readouterr().err
    (tmp_path / "annotations.json").write_text(json.dumps({"missing_frame": ann}))
    with pytest.raises(AnnotationError, match="missing_frame_rgb.jpg"):
        load_frames(tmp_path)
    with pytest.raises(AnnotationError, match="no such file"):
        load_frames(tmp_path / "nowhere")
