"""Where the bridge's child processes run (hw_bridge.child_process.ChildPlacement): the CPUs and
niceness they are given, whatever the bridge's own pinning, and the errors for placements this
machine cannot give."""
import os

import pytest

from hw_bridge.child_process import ChildPlacement, parse_cpus
from hw_bridge.clock import MonotonicClock
from hw_bridge.dxl_process import DynamixelUtensilProcess
from hw_bridge.errors import ConfigError
from hw_bridge.sim.dynamixel import PtyServos, servo_pair

ALL_CPUS = set(range(os.cpu_count() or 1))


def test_parse_cpus():
    assert parse_cpus("0") == (0,)
    assert parse_cpus("1,0") == (0, 1)
    assert parse_cpus("0-2,1") == (0, 1, 2)
    for bad in ("", "a", "0-", "1,x", "3-1"):
        with pytest.raises(ConfigError, match="CPU list"):
            parse_cpus(bad)


def test_placements_this_machine_cannot_give_are_refused():
    with pytest.raises(ConfigError, match=r"CPU\(s\) \[999\] do not exist; this machine has CPUs 0\.\."):
        ChildPlacement(cpus=(0, 999))
    with pytest.raises(ConfigError, match="empty CPU list"):
        ChildPlacement(cpus=())
    for nice in (-1, 20):
        with pytest.raises(ConfigError, match="outside 0..19"):
            ChildPlacement(nice=nice)


def _child_placement(placement: ChildPlacement | None) -> tuple[set, int]:
    servos = PtyServos(servo_pair((0.0, 0.0)))
    kwargs = {} if placement is None else {"placement": placement}
    u = DynamixelUtensilProcess(servos.path, MonotonicClock(), **kwargs)
    try:  # the child has opened its port: it placed itself before that
        pid = u.process.pid
        return os.sched_getaffinity(pid), os.getpriority(os.PRIO_PROCESS, pid)
    finally:
        u.close()
        servos.stop()


def test_a_child_runs_where_it_is_placed():
    cpus, nice = _child_placement(ChildPlacement(cpus=(0,), nice=7))
    assert cpus == {0}
    assert nice == os.getpriority(os.PRIO_PROCESS, 0) + 7


def test_a_pinned_bridge_does_not_pin_its_children_to_its_cpu():
    before = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, {max(ALL_CPUS)})  # the bridge pinned, as --pin-cpu or taskset does
        cpus, nice = _child_placement(None)
    finally:
        os.sched_setaffinity(0, before)
    assert cpus == ALL_CPUS and nice == os.getpriority(os.PRIO_PROCESS, 0)


def test_the_device_process_is_placed_too():
    from hw_bridge.hil import HilWorld, prepare

    robot, plan, rep = prepare("franka_panda", "push_pos_x")
    world = HilWorld(robot, plan, rep.trajectory, MonotonicClock(), child_placement=ChildPlacement(cpus=(0,), nice=3))
    try:
        assert world.devices is not None
        pid = world.devices.process.pid
        assert os.sched_getaffinity(pid) == {0}
        assert os.getpriority(os.PRIO_PROCESS, pid) == os.getpriority(os.PRIO_PROCESS, 0) + 3
    finally:
        world.close()
