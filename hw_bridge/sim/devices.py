"""The simulated devices of one HIL run, built in one place: the MuJoCo arm, the utensil's two
axes, the F/T sensor (an ATI CAN board or a Net F/T box) and its wrench source. The bridge's
process builds them for stepped and in-process runs (:class:`~hw_bridge.hil.HilWorld`), the
device process for real-time runs (:mod:`hw_bridge.sim.device_process`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..arm.mujoco_arm import MujocoArm
from ..ati import AtiIds, Calibration
from ..backends import FtBackend
from .ft import SimFtSensor
from .netft import SimNetFt
from .odrive import SimOdriveAxis
from .wrench import wrench_source


@dataclass(frozen=True, eq=False)
class SimDevices:
    """arm; axes: the utensil's two axes (pitch, roll); ft_sim: the F/T simulator (a Net F/T box
    is already serving); bus_nodes: what a DeviceRunner steps on the CAN bus (the ATI board, the
    ODrive axes, the arm)."""

    arm: MujocoArm
    axes: list
    ft_sim: SimFtSensor | SimNetFt
    bus_nodes: list


def build_devices(robot, plan, q0: np.ndarray, clock, ft_source, wall_at_m: float | None,
                  ft_tip_path_m: np.ndarray | None, ft_backend: FtBackend, seed: int, calibration: Calibration,
                  ids: AtiIds, axes: list | None = None) -> SimDevices:
    """Build the devices at the start joints ``q0`` (n_arm + 2,) rad. ``axes``: the utensil's
    axes if not two ODrive axes (the Dynamixel servos, which are not CAN nodes)."""
    n = robot.n_arm
    arm = MujocoArm(robot, clock, q0=np.asarray(q0[:n], float))
    if axes is None:
        axes = [SimOdriveAxis(1, pos_rad=float(q0[n])), SimOdriveAxis(2, pos_rad=float(q0[n + 1]))]
    joints = axes

    def q_full() -> np.ndarray:
        return np.concatenate([arm.read_state().q, [a.pos_rad for a in joints]])

    source = wrench_source(robot, plan, q_full, ft_source, wall_at_m, ft_tip_path_m)
    nodes: list = [a for a in axes if isinstance(a, SimOdriveAxis)] + [arm]
    ft_sim: SimFtSensor | SimNetFt
    if FtBackend(ft_backend) is FtBackend.NETFT:
        ft_sim = SimNetFt(source, now=clock.now, seed=seed).start()
    else:
        ft_sim = SimFtSensor(source, calibration, ids, seed=seed)
        nodes.insert(0, ft_sim)
    return SimDevices(arm, axes, ft_sim, nodes)
