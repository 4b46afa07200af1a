"""A real mpm push through the bridge: the same push stops at the same wall with the F/T
simulator fed by the mpm engine's fork wrench and by MuJoCo contact.

The plan is the one `repeat-feeding hil` streams (push_pos_x on the Franka, planned for the
representative item at the plate centre). In the mpm scene a soft block lies on its path against
the plate rim (the wall); the fork pushes into it until the F/T force crosses the push's 3 N end
force, then retreats. Only the part of the plan around the contact is simulated: the fork starts
``LEAD_M`` before the block's face, mid-push (``add_fork(start_s=...)`` plays the whole plan from
that plan time; the free-space rest does nothing to the food).

The recorded force goes to the bridge by *place*, not by time (``RecordedWrench`` by position):
the bridge's trajectory is time-scaled against the plan and starts after arming and tare, the mpm
series is in scene time from mid-push. Slow: ~15 s of mpm on two CPU cores plus two bridge runs.
"""
import json
from dataclasses import dataclass

import numpy as np
import pytest

import mpm
import skills
from hw_bridge.hil import prepare, run_once, tip_in_plate
from hw_bridge.sim.wrench import push_direction, save_wrench_record, series_from_mpm
from repeat_feeding.cli import main
from repeat_feeding.quality import QUALITY, Quality

pytestmark = pytest.mark.slow

#: Grid spacing, m: the pipeline's "fast" quality.
DX_M = QUALITY[Quality.FAST].dx_m
#: The food. Banana (VonMises, E 150 kPa, yield 20 kPa) is the stiffest preset of mpm/foods.toml:
#: with tofu (yield 3 kPa) and rice (granular, weak cohesion) the tines plough through the block
#: and the force never reached the 3 N end force; spaghetti (E 100 kPa) reached it ~5 mm later,
#: near the end of the planned push.
FOOD = "banana"
#: The block (plate frame, m): 3 cm wide and 1.5 cm high as the plan's item, from FACE_X_M to
#: 0.5 mm short of the rim's inner face at 0.11 m: it rests against the rim.
FACE_X_M = 0.06
BLOCK = ((FACE_X_M, -0.015, 0.0005), (0.1095, 0.015, 0.0155))
#: The fork starts this far before the block's face (contact starts ~8 mm before it, see below).
LEAD_M = 0.013
#: After the stop the fork retreats: the record goes on until it has let go of the food (the
#: bridge then reads the force of the fork's way out of the block too), at most this long.
RETREAT_S = 0.8


@dataclass(frozen=True)
class MpmPush:
    series: np.ndarray  # (K, 7) t, F, T in the sensor frame (series_from_mpm)
    tip_path_m: np.ndarray  # (K, 3) fork tip at each sample, plate frame
    stop_tip_m: np.ndarray  # (3,) fork tip at the end_force event
    wrench: "mpm.Wrench"
    fork_skin_m: float
    food_x_max_m: float


def _run_mpm(plan) -> MpmPush:
    plate = plan.plate
    pad = 4 * DX_M  # the engine keeps 1 + WALL_CELLS cells free at each side of the domain
    rim_w, slab = max(0.008, 2 * DX_M), max(0.004, 2 * DX_M)  # >= 2 cells, as simulate.build_scene
    # Cropped to the block and the end of the push path: x from just behind the fork's start to the
    # rim's outer face, y the block's width, z the plate slab to the block's top.
    lower = (FACE_X_M - LEAD_M - 0.012 - pad, -0.016 - pad, -slab - pad)
    upper = (plate.radius_m + rim_w + pad, 0.016 + pad, 0.03 + pad)
    scene = mpm.Scene(lower, upper, dx=DX_M, arch="cpu", seed=0)
    body = scene.add_food(mpm.foods.get(FOOD), *BLOCK)
    scene.add_plate(skills.Plate(plate.radius_m, plate.rim_height_m), friction=0.5, rim_width_m=rim_w,
                    thickness_m=slab)
    push = plan.phases[1]
    d = push_direction(plan)
    t_enter = float(np.interp(FACE_X_M - LEAD_M, push.tip_pos_m[:, :2] @ d, push.t_s))
    scene.add_fork(plan, friction=0.3, ft_rate_hz=500.0, start_s=-(t_enter - float(plan.phases[0].t_s[0])))
    # The wrench samples carry no fork pose: record the tip after every sample period and
    # interpolate it to the sample times (the path is smooth; the phase stop re-bases the plan
    # without a jump).
    period = 0.002
    rec = [(scene.time, *scene.fork_pose().tip_pos_m)]
    t_stop = None
    while scene.time < 1.0 + RETREAT_S:
        scene.run(period)
        rec.append((scene.time, *scene.fork_pose().tip_pos_m))
        w = scene.wrench()
        if t_stop is None and w.events:
            t_stop = w.events[0].t_s
        if t_stop is not None and (scene.time > t_stop + RETREAT_S
                                   or (scene.time > t_stop + 0.1 and np.all(w.magnitude_n[-10:] < 0.05))):
            break
    w = scene.wrench()
    r = np.array(rec)
    tip = np.column_stack([np.interp(w.t_s, r[:, 0], r[:, 1 + a]) for a in range(3)])
    ev = [e for e in w.events if e.kind == "end_force"]
    stop = tip[np.searchsorted(w.t_s, ev[0].t_s)] if ev else np.full(3, np.nan)
    return MpmPush(series_from_mpm(w), tip, stop, w, scene.fork_skin, float(scene.positions(body)[:, 0].max()))


@pytest.fixture(scope="module")
def push():
    robot, plan, rep = prepare("franka_panda", "push_pos_x")
    assert rep.feasible
    return robot, plan, rep.trajectory


@pytest.fixture(scope="module")
def sim(push):
    return _run_mpm(push[1])


def test_the_mpm_fork_stops_on_the_end_force_against_the_block(push, sim):
    _, plan, _ = push
    w = sim.wrench
    ends = [e for e in w.events if e.kind == "end_force"]
    assert len(ends) == 1 and ends[0].phase == "push" and ends[0].force_n >= plan.phases[1].end_force_n
    assert not [e for e in w.events if e.kind == "limit_force"]
    # Real contact, no force before it: zero in free space, then the block resists the push
    # (-x on the fork) and the force rises through 3 N; it has let go by the end of the record.
    assert w.magnitude_n[:20].max() < 0.05 and w.magnitude_n[-10:].max() < 0.05
    pushing = (w.phase_index == 1) & (w.magnitude_n > 1.0)
    assert pushing.sum() > 20 and np.all(w.force_world_n[pushing, 0] < 0)
    # Stopped at the block, short of where the push was planned to end; the block stayed
    # against the rim.
    assert sim.stop_tip_m[0] < plan.phases[1].tip_pos_m[-1, 0] - 0.004
    assert sim.food_x_max_m < plan.plate.radius_m + 0.002


def test_the_bridge_with_the_mpm_series_stops_where_the_mpm_fork_did_and_at_the_mujoco_wall(push, sim):
    robot, plan, traj = push
    rec = run_once(robot, plan, traj, ft_source=sim.series, ft_tip_path_m=sim.tip_path_m, max_duration_s=12.0)
    r = rec.result
    assert r.completed and not r.safety_stops
    assert [p["phase_name"] for p in r.phase_stops] == ["push"]
    assert r.phase_stops[0]["force_n"] >= plan.phases[1].end_force_n
    x_rec = rec.tip_at_phase_stop_m[0][0]
    # The bridge reads the force the mpm fork felt where its own tip is, so it crosses 3 N where
    # the mpm fork did: at the push speed there (~15 mm/s) a 2 ms control cycle or F/T sample is
    # 0.03 mm; the rest is the arm's IK tracking of the plan. 0.5 mm is over ten times that.
    assert abs(x_rec - sim.stop_tip_m[0]) < 0.0005

    # The same wall for the MuJoCo-contact source: the block's face as the mpm fork meets it.
    # mpm's fork acts on every grid node within fork_skin (= dx) of its boxes, so its contact
    # face is fork_skin ahead of the tines that MuJoCo collides: the wall is at FACE - fork_skin.
    wall = FACE_X_M - sim.fork_skin_m
    mj = run_once(robot, plan, traj, wall_at_m=wall)
    assert [p["phase_name"] for p in mj.result.phase_stops] == ["push"] and not mj.result.safety_stops
    x_mj = mj.tip_at_phase_stop_m[0][0]
    # Half a cell and what the two walls' stiffness differ by. The block's face is resolved to one
    # grid cell: shifting the grid by a quarter cell at a time moved the mpm stop over 2.6 mm
    # (with the earlier, wider fork boxes); the two foods' stiffness differs too (MuJoCo's block:
    # 3 N at 3 mm whatever presses it, less the 1 mm by which the tines lead the tip; the banana:
    # 3 N ~3-7 mm after the first contact, and later for the fork's row, which narrows to 12 mm at
    # the tips that meet it). With the one fork geometry the mpm stop is ~3.0 mm past MuJoCo's.
    assert abs(x_rec - x_mj) < 0.0035
    assert abs(sim.stop_tip_m[0] - x_mj) < 0.0035


def test_played_by_time_the_same_series_would_be_over_before_the_tip_reaches_the_block(push, sim):
    """Why by position: played from the first F/T request on (at rest, before streaming), the
    series, which starts mid-push in scene time, ends long before the streamed tip gets to where
    it starts."""
    robot, _, traj = push
    x = np.array([tip_in_plate(robot, q)[0] for q in traj.q])
    t_arrive = float(traj.t[np.argmax(x >= sim.tip_path_m[0, 0])])
    assert sim.series[-1, 0] < 0.5 * t_arrive


def test_hil_command_streams_a_saved_mpm_record(push, sim, tmp_path, capsys):
    path = tmp_path / "mpm_push.npz"
    save_wrench_record(path, sim.series, sim.tip_path_m)
    rc = main(["hil", "--robot", "franka_panda", "--skill", "push_pos_x", "--wrench", str(path), "--clock", "sim",
               "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["ok"] and out["wrench_played_by"] == "position" and out["wall_at_m"] is None
    assert [p["phase_name"] for p in out["phase_stops"]] == ["push"] and not out["safety_stops"]
    assert abs(out["runs"][0]["tip_at_phase_stop_m"][0][0] - sim.stop_tip_m[0]) < 0.0005
