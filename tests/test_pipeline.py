"""The REPeat loop on synthetic plates: perception -> prediction -> decision -> validation.

The batched MPM physics of the candidates is exercised in test_simulate_candidates.py; here the
loop's own wiring is tested (with the simulator replaced where a test says so).
"""
import json

import numpy as np
import pytest

import perception
from repeat_feeding import pipeline
from repeat_feeding.pipeline import LoopConfig, run_plate
from repeat_feeding.simulate import SimOutcome


@pytest.fixture(scope="module")
def small_plate():
    return perception.synthetic.load_plate("plate_02", width=160, height=120)


def test_direct_acquisition_wins_and_no_simulation_runs(small_plate, monkeypatch):
    obs, truth = small_plate

    def no_sim(*a, **k):
        raise AssertionError("no simulation may run when direct acquisition is good enough")

    monkeypatch.setattr(pipeline, "simulate_candidates", no_sim)
    res = run_plate(obs, LoopConfig(threshold=0.05, arch="cpu"))
    assert len(res.items) >= 1
    for r in res.items:
        assert not r.decision.simulated
        assert [s.purpose for s in r.decision.steps] == ["acquisition"]
        rep = r.reports[r.decision.steps[0].skill]
        assert rep.feasible, rep.reasons
    d = json.loads(json.dumps(res.to_dict()))
    assert d["schema_version"] == 1 and d["type"] == "REPeatPlan"
    assert d["predictor"].startswith("feature prior")
    step = d["items"][0]["steps"][0]
    assert step["plan"]["type"] == "SkillPlan" and step["validation"]["feasible"] is True
    assert set(d["timings_s"]) >= {"segment", "predict", "validate"}


@pytest.mark.parametrize("with_item_map", [False, True], ids=["by_colour", "by_item_map"])
def test_candidate_outcomes_are_resegmented_and_repredicted(monkeypatch, with_item_map):
    """Stub physics: every candidate leaves the plate as it was observed. The loop must find the
    item again in each rendered outcome, re-predict it, and (nothing improving) acquire directly."""
    obs, truth = perception.synthetic.load_plate("plate_02")
    from repeat_feeding.simulate import render_outcome

    calls = []

    def fake_simulate(items, plate, plans, camera, quality, arch, seed):
        calls.append(sorted(plans))
        pos = np.concatenate([s.positions_m for s in items])
        slices, k = [], 0
        for s in items:
            slices.append(slice(k, k + len(s.positions_m)))
            k += len(s.positions_m)
        o, item_map = render_outcome(pos, items, camera, plate)
        return [SimOutcome(a, pos, tuple(slices), o.rgb, o.depth, sim_time_s=0.1, particle_spacing_m=o.particle_spacing_m,
                           item_map=item_map if with_item_map else None) for a in plans]

    monkeypatch.setattr(pipeline, "simulate_candidates", fake_simulate)
    res = run_plate(obs, LoopConfig(threshold=0.999, arch="cpu", candidates=("push_pos_x", "cut")))
    assert calls and all(c == ["cut", "push_pos_x"] for c in calls)
    simulated = [r for r in res.items if r.decision.simulated]
    assert simulated
    for r in simulated:
        found = [c for c in r.decision.candidates if c.success is not None]
        assert found, [c.error for c in r.decision.candidates]
        # The unchanged item predicts (about) what it did before: no candidate beats direct.
        assert [s.purpose for s in r.decision.steps] == ["acquisition"]
    table = res.to_dict()["items"][0]["candidates"]
    assert {c["action"] for c in table} == {"push_pos_x", "cut"}


def test_no_food_gives_an_empty_plan(small_plate):
    obs, _ = small_plate
    empty = perception.synthetic.make_plate("simple", seed=3, width=160, height=120)[0]
    plate_only = perception.Observation(np.full_like(empty.rgb, 235), np.where(empty.depth > 0, empty.depth.max(), 0),
                                        empty.K, empty.camera_pose)
    res = run_plate(plate_only, LoopConfig(arch="cpu"))
    assert res.items == [] and res.messages


def test_bad_config_values_are_named():
    with pytest.raises(ValueError, match="quality"):
        LoopConfig(quality="ultra")
    with pytest.raises(ValueError, match="unknown candidates"):
        LoopConfig(candidates=("juggle",))


@pytest.mark.parametrize("with_item_map", [False, True], ids=["by_colour", "by_item_map"])
def test_a_neighbour_moved_onto_the_target_is_not_taken_for_it(monkeypatch, with_item_map):
    """Stub physics: the candidate removes the target and leaves a neighbour of another food
    where the target was. Whatever that neighbour predicts, it is not the target: neither when
    the outcome is segmented by colour nor by the item each pixel shows."""
    obs, truth = perception.synthetic.load_plate("plate_02")
    from perception.sim2real import SceneState, sim2real_indexed

    def fake_simulate(items, plate, plans, camera, quality, arch, seed):
        target = next(iter(plans.values())).food["centroid_m"]
        k = int(np.argmin([np.linalg.norm(s.positions_m[:, :2].mean(0) - target[:2]) for s in items]))
        j = (k + 1) % len(items)
        moved = [s.positions_m.copy() for s in items]
        moved[j] = moved[j] - moved[j].mean(0) + np.r_[target[:2], moved[j].mean(0)[2]]  # onto the target's place
        moved[k] = moved[k][:0]  # the target is gone
        pos = np.concatenate(moved)
        col = np.concatenate([s.colors[: len(m)] for s, m in zip(items, moved, strict=True)])
        ends = np.cumsum([0] + [len(m) for m in moved])
        slices = tuple(slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:], strict=True))
        o, index = sim2real_indexed(SceneState(pos, col, float(items[0].particle_volume_m3), plate), camera)
        owner = np.repeat(np.arange(len(moved), dtype=np.int16), [len(m) for m in moved])
        item_map = np.where(index >= 0, owner[np.maximum(index, 0)], -1).astype(np.int16) if with_item_map else None
        # the target's slice is empty: point the loop at where it was through a one-particle stand-in
        pos = np.concatenate([pos, np.array([[target[0], target[1], 0.0]])])
        slices = tuple(slice(len(pos) - 1, len(pos)) if i == k else s for i, s in enumerate(slices))
        return [SimOutcome(a, pos, slices, o.rgb, o.depth, sim_time_s=0.1, item_map=item_map) for a in plans]

    monkeypatch.setattr(pipeline, "simulate_candidates", fake_simulate)
    res = run_plate(obs, LoopConfig(threshold=0.999, arch="cpu", candidates=("push_pos_x",)))
    simulated = [r for r in res.items if r.decision.simulated]
    assert simulated
    for r in simulated:
        (c,) = r.decision.candidates
        assert c.success is None and "not found again" in c.error
        assert [s.purpose for s in r.decision.steps] == ["acquisition"]


def test_a_piece_is_matched_on_the_particles_it_came_from():
    """A corner cut off a large item lies further from the item's centroid than MATCH_RADIUS_M
    but on the item's own particles: given the particles, reobserve finds it; given only their
    centroid, it does not."""
    from perception.spanet_soft import make_predictor
    from skills import Plate

    obs, truth = perception.synthetic.load_plate("plate_02")
    piece = truth.items[0]
    away = np.array([pipeline.MATCH_RADIUS_M + 0.03, 0.0])
    # The "item": a bulk of particles whose centroid is far from the piece, and one particle
    # lying on the piece (within ON_ITEM_RADIUS_M of its perceived centroid).
    bulk = np.tile(piece.xy + away, (50, 1))
    on_piece = piece.xy + np.array([0.002, 0.0])
    particles = np.vstack([bulk, on_piece[None]])
    predictor = make_predictor(None)
    by_centroid = pipeline.reobserve(obs, piece.food_class, particles.mean(axis=0), Plate(), predictor)
    assert not by_centroid.found
    by_particles = pipeline.reobserve(obs, piece.food_class, particles, Plate(), predictor)
    assert by_particles.found
    assert np.linalg.norm(by_particles.item.xy - piece.xy) < 0.005
    # Another food's instance on those particles is never the item.
    other = next(f for f in ("jello", "tofu", "rice") if f != piece.food_class)
    assert not pipeline.reobserve(obs, other, particles, Plate(), predictor).found


def test_a_crumb_torn_off_the_target_is_not_taken_for_a_bite(monkeypatch):
    """Stub physics: the candidate tears 7 particles (~0.8 cm^3) off the target and drops them
    3 cm away. Rendered, the crumb's splats look like a bite-sized piece (perception's volume of
    it is larger than a bite) and would predict better than the block; the simulated volume under
    it is below a bite, so the loop re-sees the block."""
    obs, truth = perception.synthetic.load_plate("plate_02")
    from perception.classifiers import BITE_MIN_M3
    from repeat_feeding.simulate import render_outcome

    seen = {}

    def fake_simulate(items, plate, plans, camera, quality, arch, seed):
        target = next(iter(plans.values())).food["centroid_m"]
        k = int(np.argmin([np.linalg.norm(s.positions_m[:, :2].mean(0) - target[:2]) for s in items]))
        x = items[k].positions_m.copy()
        centre = x[:, :2].mean(0)
        out = -centre / np.linalg.norm(centre)  # towards the plate centre
        edge = np.argsort((x[:, :2] - centre) @ out)
        crumb = edge[-7:]
        # a sliver: a row of particles 7 mm up (its splats read as a solid strip to the floor),
        # 3 cm beyond the block's edge
        sp = float(np.cbrt(items[k].particle_volume_m3))
        base = x[edge[-1], :2] + 0.03 * out
        along = np.array([-out[1], out[0]])
        x[crumb] = [[*(base + sp * (i - 3) * along), 0.007] for i in range(7)]
        moved = [s.positions_m if i != k else x for i, s in enumerate(items)]
        its = [s if i != k else type(s)(s.item, x, s.colors, s.preset, s.particle_volume_m3) for i, s in enumerate(items)]
        pos = np.concatenate(moved)
        ends = np.cumsum([0] + [len(m) for m in moved])
        slices = tuple(slice(int(a), int(b)) for a, b in zip(ends[:-1], ends[1:], strict=True))
        o, item_map = render_outcome(pos, its, camera, plate)
        seen["crumb_m3"] = 7 * items[k].particle_volume_m3
        return [SimOutcome(a, pos, slices, o.rgb, o.depth, sim_time_s=0.1, particle_spacing_m=o.particle_spacing_m,
                           item_map=item_map) for a in plans]

    monkeypatch.setattr(pipeline, "simulate_candidates", fake_simulate)
    res = run_plate(obs, LoopConfig(threshold=0.999, arch="cpu", candidates=("push_pos_x",)))
    assert seen and seen["crumb_m3"] < BITE_MIN_M3
    for r in [r for r in res.items if r.decision.simulated]:
        again = r.outcome_items["push_pos_x"]
        assert again.volume_m3 > 0.5 * r.item.volume_m3  # the item, not the crumb


def test_a_food_outside_the_ten_classes_is_not_planned_and_the_plan_says_so(tmp_path):
    from perception.real2sim import UNKNOWN_STAND_IN_PRESET, real2sim
    from perception.synthetic import Box, analytic_plate
    from skills import UNKNOWN_FOOD

    obs, masks = analytic_plate([Box("tofu", (0.0, -0.03), (0.04, 0.025), 0.02, 0.4), Box("tofu", (0.0, 0.04), (0.03, 0.03), 0.015)],
                                320, 240)
    rgb = obs.rgb.copy()
    rgb[masks[1]] = (30, 70, 220)  # a blue no food of the ten classes has
    obs = perception.Observation(rgb, obs.depth, obs.K, obs.camera_pose)
    # Real2Sim gives the unknown item its geometry, and particles of the stand-in preset
    content = real2sim(obs, perception.segment(obs), dx_m=0.006, particles_per_cell=2.0)
    unknown = [c for c in content.items if c.item.food_class == UNKNOWN_FOOD]
    assert len(unknown) == 1 and unknown[0].preset == UNKNOWN_STAND_IN_PRESET and len(unknown[0].positions_m) > 0
    assert unknown[0].item.volume_m3 > 5e-6
    res = run_plate(obs, LoopConfig(threshold=0.05, arch="cpu"))
    assert [r.item.food_class for r in res.items] == ["tofu"]
    assert any("outside the ten classes" in m and "not planned" in m for m in res.messages)
    d = json.loads(json.dumps(res.to_dict()))
    assert [u["food_class"] for u in d["unknown_items"]] == [UNKNOWN_FOOD]
