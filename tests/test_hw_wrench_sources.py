"""Wrench sources of the F/T simulator: MuJoCo contact with the wall, recorded playback (by time and
by position), the record file, the mpm hand-off conversion and the synthesized push series."""
import types

import numpy as np
import pytest

import robots
from hw_bridge.errors import ConfigError
from hw_bridge.sim.wrench import (
    MujocoContactWrench,
    RecordedWrench,
    load_wrench_record,
    nearest_on_path,
    push_direction,
    save_wrench_record,
    series_from_mpm,
)


@pytest.fixture(scope="module")
def panda():
    return robots.load("franka_panda")


def test_contact_force_rises_with_penetration_into_the_wall():
    from hw_bridge.hil import prepare

    robot, plan, rep = prepare("franka_panda", "push_pos_x")
    traj = rep.trajectory
    q = {"q": traj.q[0]}
    src = MujocoContactWrench(robot, lambda: q["q"], wall_at_m=0.0, direction=push_direction(plan))
    assert np.allclose(src(0.0), 0.0) and src.contacts == []  # at the start: in the air
    mags = []
    for k in range(len(traj.t)):
        q["q"] = traj.q[k]
        f = np.linalg.norm(src(0.0)[:3])
        if f > 0 or mags:
            mags.append(f)
        if len(mags) >= 60 or (mags and mags[-1] > 3.5):
            break
    assert "hil_wall" in src.contacts
    # Along the push the tines go deeper into the block: the force grows through the 3 N end force.
    assert mags[0] < 3.0 < mags[-1] and np.all(np.diff(mags) > 0)


def test_recorded_series_plays_from_the_first_call():
    s = np.array([[0.0, 0, 0, 0, 0, 0, 0], [1.0, 2, 0, 4, 0, 0, 0.1]])
    r = RecordedWrench(s)
    np.testing.assert_allclose(r(10.0), 0.0)
    np.testing.assert_allclose(r(10.5), [1, 0, 2, 0, 0, 0.05])
    np.testing.assert_allclose(r(99.0), s[1, 1:])  # held at the end
    with pytest.raises(ConfigError, match=r"\(K >= 2, 7\)"):
        RecordedWrench(np.zeros((3, 6)))
    with pytest.raises(ConfigError, match="strictly increasing"):
        RecordedWrench(np.zeros((3, 7)))


def test_nearest_on_path_walks_forward_and_keeps_a_push_apart_from_its_retreat():
    # A push along +x to x = 2, then a retreat back and up that passes over the push.
    path = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [1.5, 0, 1], [1, 0, 2]])
    assert nearest_on_path(path, [-5.0, 0, 3]) == (0, 0.0, pytest.approx(np.hypot(5, 3)))  # not there yet
    i, u, d = nearest_on_path(path, [1.5, 0, 0.1])
    assert (i, u) == (1, pytest.approx(0.5)) and d == pytest.approx(0.1)
    # A point about as near the push as the retreat: from the start it is on the push (the first
    # local minimum); from segment 2 on (the cursor after the push) it is on the retreat.
    assert nearest_on_path(path, [1.5, 0, 0.3])[:2] == (1, pytest.approx(0.5))
    assert nearest_on_path(path, [1.5, 0, 0.3], start=2)[:2] == (2, pytest.approx(0.44))
    assert nearest_on_path(path, [9.0, 0, 9], start=3)[:2] == (3, 1.0)  # past the end: held there


def test_recorded_series_played_by_position_follows_the_tip_not_the_clock():
    # Force rises 0 -> 3 N over x 0..3 mm along +x (three rows), whatever the times.
    s = np.array([[0.0, 0, 0, 0, 0, 0, 0], [0.001, -1.5, 0, 0, 0, 0, 0], [0.002, -3, 0, 0, 0, 0, 0]])
    path = np.array([[0.0, 0, 0.005], [0.0015, 0, 0.005], [0.003, 0, 0.005]])
    tip = {"p": np.array([-0.05, 0, 0.05])}
    r = RecordedWrench(s, path, tip=lambda: tip["p"])
    np.testing.assert_allclose(r(100.0), 0.0)  # before the path: the first row
    tip["p"] = np.array([0.00075, 0, 0.005])
    np.testing.assert_allclose(r(0.0)[0], -0.75)
    assert r.distance_m == pytest.approx(0.0)
    tip["p"] = np.array([0.01, 0, 0.005])
    np.testing.assert_allclose(r(-3.0)[0], -3.0)  # past its end: the last row
    with pytest.raises(ConfigError, match=r"\(3, 3\), one position per series row"):
        RecordedWrench(s, path[:2], tip=lambda: np.zeros(3))
    with pytest.raises(ConfigError, match="needs tip"):
        RecordedWrench(s, path)


def test_wrench_record_file_round_trip_and_errors(tmp_path):
    s = np.array([[0.0, 0, 0, 0, 0, 0, 0], [0.5, 1, 2, 3, 0, 0, 0]])
    path = np.array([[0.0, 0, 0], [0.01, 0, 0]])
    save_wrench_record(tmp_path / "a.npz", s, path)
    got, tip = load_wrench_record(tmp_path / "a.npz")
    np.testing.assert_array_equal(got, s)
    np.testing.assert_array_equal(tip, path)
    save_wrench_record(tmp_path / "b.npz", s)
    assert load_wrench_record(tmp_path / "b.npz")[1] is None
    np.savez(tmp_path / "c.npz", other=s)
    with pytest.raises(ConfigError, match=r"c\.npz: a wrench record needs an array 'series'"):
        load_wrench_record(tmp_path / "c.npz")
    (tmp_path / "d.npz").write_text("not a zip")
    with pytest.raises(ConfigError, match=r"d\.npz: not a wrench record"):
        load_wrench_record(tmp_path / "d.npz")
    np.savez(tmp_path / "e.npz", series=s[:, :6])
    with pytest.raises(ConfigError, match=r"e\.npz: a recorded wrench series must be \(K >= 2, 7\)"):
        load_wrench_record(tmp_path / "e.npz")


def test_series_from_an_mpm_wrench():
    w = types.SimpleNamespace(t_s=np.array([0.5, 0.6, 0.7]), force_n=np.ones((3, 3)), torque_nm=np.zeros((3, 3)))
    s = series_from_mpm(w)
    assert s.shape == (3, 7)
    np.testing.assert_allclose(s[:, 0], [0.0, 0.1, 0.2])
    with pytest.raises(ConfigError, match=">= 2 samples"):
        series_from_mpm(types.SimpleNamespace(t_s=np.array([0.0]), force_n=np.ones((1, 3)), torque_nm=np.zeros((1, 3))))


def test_push_direction_of_each_push(panda):
    from robots.validation_cases import food_at, plan_skill

    for skill, want in (("push_pos_x", (1, 0)), ("push_neg_x", (-1, 0)), ("push_pos_y", (0, 1)), ("push_neg_y", (0, -1))):
        d = push_direction(plan_skill(skill, food_at(skill, 0, 0, 0), panda.plate))
        np.testing.assert_allclose(d, want, atol=1e-6)
    with pytest.raises(ConfigError, match="no push"):
        push_direction(plan_skill("skewer", food_at("skewer", 0, 0, 0), panda.plate))
