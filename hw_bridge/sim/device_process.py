"""The simulated devices of a real-time HIL run in a process of their own.

In one process the simulated F/T board, utensil axes and arm are Python threads that compete
with the control loop for the interpreter: every cycle's F/T reply waited for the simulator's
thread to get the GIL, compute the contact wrench and hand the frames to the bridge's receive
thread. Real devices do not share the bridge's interpreter either. Here they run in a child
process and reach the bridge as real ones would: the CAN nodes over a :class:`UdpBus` (the
cable), the Net F/T over its own UDP socket, the arm over :class:`~hw_bridge.arm.udp_arm.UdpArm`
(its network interface), FLAIR's Dynamixel servos behind a pseudo-terminal (their USB serial
adapter). A pipe carries what no cable does: the ports at start, the injected device faults,
and the end.

The child comes from a fork server (:mod:`hw_bridge.child_process`) that has imported the
simulators once, so starting one costs a fork and loading the robot's model, not a new
interpreter. As with any multiprocessing child, it imports the main module: a script that runs a
real-time HIL must guard its entry point with ``if __name__ == "__main__":``.
"""
from __future__ import annotations

import socket
import threading
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from ..backends import FtBackend, UtensilBackend
from ..child_process import ChildPlacement, forkserver_context
from ..errors import HwBridgeError

#: Modules the fork server imports once, so each device process starts warm.
PRELOAD = ["hw_bridge.sim.device_process", "hw_bridge.sim.wrench", "hw_bridge.sim.netft", "hw_bridge.sim.dynamixel",
           "robots"]


class DeviceProcessError(HwBridgeError):
    """The device process did not start, or died and did not say why."""


@dataclass(frozen=True)
class DeviceSpec:
    """What the child builds. robot_name: ``robots.load`` name; plan: the SkillPlan (its push
    direction faces the wall); q0: (n_arm + 2,) start joints, rad; ft_source, wall_at_m,
    ft_tip_path_m: the F/T source (see :func:`~hw_bridge.sim.wrench.wrench_source`; a callable
    must be picklable, e.g. :func:`~hw_bridge.sim.wrench.no_wrench`); ft_backend: ATI CAN board or
    Net F/T box; seed: the F/T noise; peers: the bridge-side UDP bus ports that get every frame;
    utensil_backend: two ODrive axes on the bus, or FLAIR's two Dynamixel servos behind a
    pseudo-terminal (:class:`~hw_bridge.sim.dynamixel.PtyServos`); placement: the child's CPUs and
    niceness (default every CPU, nice 0)."""

    robot_name: str
    plan: object
    q0: tuple
    ft_source: object
    wall_at_m: float | None
    ft_tip_path_m: np.ndarray | None
    ft_backend: FtBackend
    seed: int
    peers: tuple
    utensil_backend: UtensilBackend = UtensilBackend.ODRIVE
    placement: ChildPlacement = ChildPlacement()


class _ArmServer:
    """The simulated arm's network side: applies each target datagram, answers with the state,
    and sends the state at least every ``state_period_s`` to the last client."""

    def __init__(self, arm, clock, state_period_s: float = 0.01):
        from ..arm import udp_arm

        self._m = udp_arm
        self.arm, self.clock, self.period = arm, clock, state_period_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(state_period_s)
        self.port = self.sock.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="sim-arm-server", daemon=True)

    def _state(self) -> bytes:
        st = self.arm.read_state()
        return self._m.encode_state(st.t_s, st.q.tolist(), st.qd.tolist(), st.fault)

    def _loop(self) -> None:
        from ..arm.base import ArmFault

        m, peer, last = self._m, None, 0.0
        while not self._stop.is_set():
            try:
                data, sender = self.sock.recvfrom(65536)
            except (TimeoutError, ConnectionRefusedError):
                data = None
            if data is not None:
                try:
                    kind, *fields = m.decode(data)
                except m.ArmLinkError:
                    continue  # not this link's datagram: an arm ignores it
                peer = sender
                if kind == m.TARGET:
                    try:
                        self.arm.send_target(np.asarray(fields[0]), np.asarray(fields[1]))
                    except ArmFault:
                        pass  # the state it answers with carries the fault
                elif kind == m.STOP:
                    self.arm.stop()
                elif kind == m.CLOSE:
                    peer = None
            now = self.clock.now()
            if peer is not None and (data is not None or now - last >= self.period):
                try:
                    self.sock.sendto(self._state(), peer)
                except OSError:
                    peer = None
                last = now

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.sock.close()


def _serve(spec: DeviceSpec, conn) -> None:
    """The child: build the devices, report their ports, apply faults until told to end."""
    import robots

    from ..ati import AtiIds, nano25_like_calibration
    from ..clock import MonotonicClock
    from ..faults import apply_device_fault
    from .devices import build_devices
    from .dynamixel import PtyServos, servo_pair
    from .netft import SimNetFt
    from .runner import DeviceRunner
    from .udp_bus import UdpBus

    pty = None
    try:
        spec.placement.apply()
        clock = MonotonicClock()
        robot = robots.load(spec.robot_name)
        q0 = np.asarray(spec.q0, float)
        servos = None
        if spec.utensil_backend is UtensilBackend.DYNAMIXEL:
            n = robot.n_arm
            servos = servo_pair((float(q0[n]), float(q0[n + 1])), t0_s=clock.now())
        dev = build_devices(robot, spec.plan, q0, clock, spec.ft_source, spec.wall_at_m,
                            spec.ft_tip_path_m, spec.ft_backend, spec.seed, nano25_like_calibration(), AtiIds(),
                            axes=servos)
        if servos is not None:
            pty = PtyServos(servos, clock.now)
        arm, axes, ft_sim = dev.arm, dev.axes, dev.ft_sim
        netft = ft_sim if isinstance(ft_sim, SimNetFt) else None
        bus = UdpBus(peers=spec.peers)
        nodes = dev.bus_nodes
        runner = DeviceRunner(bus, nodes, clock)
        server = _ArmServer(arm, clock)
        runner.start()
        server.start()
    except BaseException as e:
        conn.send(("error", repr(e)))
        raise
    conn.send(("ready", {"bus_port": bus.port, "arm_port": server.port,
                         "netft": None if netft is None else (netft.udp_port, netft.tcp_port, netft.cpf, netft.cpt),
                         "dynamixel_port": None if pty is None else pty.path,
                         "heartbeat_period_s": getattr(axes[0], "heartbeat_period_s", 0.0)}))
    world = SimpleNamespace(ft_sim=ft_sim, axes=axes)
    try:
        while True:
            try:
                cmd = conn.recv()
            except EOFError:
                return  # the bridge's process is gone
            if cmd[0] == "fault":
                apply_device_fault(cmd[1], world, cmd[2], cmd[3])
            elif cmd[0] == "close":
                break
    finally:
        runner.stop()
        server.stop()
        if netft is not None:
            netft.stop()
        if pty is not None:
            pty.stop()
        bus.shutdown()
    conn.send(("closed", {"runner_errors": runner.errors + ([] if pty is None else pty.errors),
                          "arm_targets": arm.targets,
                          "utensil_setpoints": [getattr(a, "setpoints", None) for a in axes]}))


class DeviceProcess:
    """The parent's handle: starts the child and waits for its ports.

    Attributes (once started): bus_port, arm_port, netft ((udp, tcp, counts per force, counts per
    torque) or None), dynamixel_port (the servos' pseudo-terminal, or None), heartbeat_period_s
    (the utensil axes').

    Raises:
        DeviceProcessError: the child reported an error or did not answer within ``start_timeout_s``.
    """

    def __init__(self, spec: DeviceSpec, start_timeout_s: float = 30.0):
        ctx = forkserver_context(PRELOAD)
        self._conn, child = ctx.Pipe()
        self.process = ctx.Process(target=_serve, args=(spec, child), name="hil-devices", daemon=True)
        self.process.start()
        child.close()
        if not self._conn.poll(start_timeout_s):
            self.process.kill()
            raise DeviceProcessError(f"the device process did not start within {start_timeout_s} s")
        try:
            kind, info = self._conn.recv()
        except EOFError:
            self.process.join(2.0)
            raise DeviceProcessError(
                f"the device process exited (code {self.process.exitcode}) before it started; a script that runs "
                "real-time HIL must guard its entry point with `if __name__ == \"__main__\":` (the child imports "
                "the main module, see multiprocessing's 'safe importing of main module')") from None
        if kind != "ready":
            self.process.join(2.0)
            raise DeviceProcessError(f"the device process failed to start: {info}")
        self.bus_port: int = info["bus_port"]
        self.arm_port: int = info["arm_port"]
        self.netft: tuple | None = info["netft"]
        self.dynamixel_port: str | None = info["dynamixel_port"]
        self.heartbeat_period_s: float = info["heartbeat_period_s"]
        self.closed_info: dict | None = None

    def apply_fault(self, name: str, t_s: float, spike_n: float) -> None:
        """Switch a device into a fault (see :func:`~hw_bridge.faults.apply_device_fault`)."""
        self._conn.send(("fault", name, t_s, spike_n))

    def close(self, timeout_s: float = 5.0) -> dict | None:
        """End the child (idempotent); its last words (runner errors, targets) or None."""
        if self.closed_info is not None or not self.process.is_alive():
            return self.closed_info
        try:
            self._conn.send(("close",))
            if self._conn.poll(timeout_s):
                kind, info = self._conn.recv()
                self.closed_info = info if kind == "closed" else None
        except (BrokenPipeError, EOFError, OSError):
            pass
        self.process.join(timeout_s)
        if self.process.is_alive():
            self.process.kill()
        self._conn.close()
        return self.closed_info
