"""Hardware in the loop without hardware: the whole bridge against simulated devices on a
python-can virtual bus (``repeat-feeding hil``)."""
from __future__ import annotations

import dataclasses
import math
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from . import ati
from .arm.mujoco_arm import MujocoArm
from .arm.udp_arm import UdpArm
from .ati import AtiIds, nano25_like_calibration
from .backends import DynamixelWorker, FtBackend, UtensilBackend
from .bridge import BusEndpoint
from .child_process import ChildPlacement
from .clock import BusyWaitClock, MonotonicClock, SimClock
from .dxl_process import DynamixelUtensilProcess
from .dxl_utensil import DynamixelUtensil, dynamixel_options, open_port
from .errors import ConfigError
from .executor import PlanExecutor, phase_specs
from .faults import BUS_FAULTS, BusFault, FaultyBus, apply_device_fault, detection_window_s, stop_causes
from .ft_client import FtClient
from .netft_client import DATAGRAM_FAULTS, DatagramFault, NetFtClient
from .protocol import STOP_ID
from .records import TARE_FILE, FlightRecorder, SessionLog
from .sim.bus import loopback_bus
from .sim.device_process import DeviceProcess, DeviceSpec
from .sim.devices import build_devices
from .sim.dynamixel import SimServo, fake_port_handler, servo_pair
from .sim.ft import SimFtSensor
from .sim.netft import SimNetFt
from .sim.odrive import SimOdriveAxis
from .sim.runner import DeviceRunner
from .sim.udp_bus import UdpBus
from .sim.wrench import check_wrench_source, push_direction
from .stop_logic import MonitorConfig, StopMonitor
from .streamer import StreamConfig, Streamer, StreamResult
from .utensil import UtensilClient


def default_wall_at_m(robot, plan) -> float | None:
    """Midway along the push (plate frame, along the push direction), or None for a skill that
    does not push."""
    try:
        d = push_direction(plan)
    except ConfigError:
        return None
    ph = next(p for p in plan.phases if p.end_force_n is not None)
    s0, s1 = float(ph.tip_pos_m[0, :2] @ d), float(ph.tip_pos_m[-1, :2] @ d)
    return 0.5 * (s0 + s1)


class HilWorld:
    """Simulated devices + the bridge's clients on one virtual bus.

    Args:
        robot: a ``robots.Robot``; plan: the SkillPlan; trajectory: its validated trajectory.
        clock: SimClock (devices stepped by the clock) or MonotonicClock (devices in a thread).
        ft_source: "mujoco" (contact with a wall at ``wall_at_m``) or a (K, 7) recorded series.
        bus_fault: an optional fault on the frames the bridge receives.
        ft_tip_path_m: with a recorded series, the simulated tip's (K, 3) plate-frame path: the
            series is then played by where the arm's tip is (``RecordedWrench`` by position),
            not from the first request on.
        ft_backend: the F/T's link: an ATI board on the virtual CAN bus, or a Net F/T box on
            127.0.0.1 (:class:`~hw_bridge.sim.netft.SimNetFt`, on the bridge clock's time).
        datagram_fault: with the Net F/T, an optional fault on the datagrams the bridge receives.
        utensil_backend: the utensil's drives: ODrive axes on the CAN bus, or two Dynamixel
            servos behind a fake serial port (:mod:`hw_bridge.sim.dynamixel`; on the stepped clock
            the utensil is read at its ticks, in real time by its worker thread).
        device_process: run the simulated devices in a process of their own
            (:mod:`hw_bridge.sim.device_process`: CAN over a UDP bus, the arm over UDP), so they do
            not compete with the control loop for its interpreter. Default: in real time with the
            ODrive utensil; a stepped clock keeps them in this process, stepped by it.
        dynamixel_worker: with the Dynamixel utensil and the devices in their own process, where
            the utensil's write-and-read cycle runs: a process of its own (default,
            :class:`~hw_bridge.dxl_process.DynamixelUtensilProcess`) or a thread of the bridge's.
        child_placement: the CPUs and niceness of the bridge's child processes (the device
            process, the Dynamixel worker); default every CPU, nice 0.
    """

    def __init__(self, robot, plan, trajectory, clock, ft_source="mujoco", wall_at_m: float | None = None,
                 bus_fault: BusFault | None = None, seed: int = 0, log_dir: str | Path | None = None,
                 monitor_config: MonitorConfig = MonitorConfig(), rate_hz: float = 500.0, bus_monitor: bool = True,
                 ft_tip_path_m: np.ndarray | None = None, ft_backend: FtBackend = FtBackend.ATI_CAN,
                 datagram_fault: DatagramFault | None = None, utensil_backend: UtensilBackend = UtensilBackend.ODRIVE,
                 device_process: bool | None = None, dynamixel_worker: DynamixelWorker = DynamixelWorker.PROCESS,
                 child_placement: ChildPlacement = ChildPlacement()):
        self.ft_backend = FtBackend(ft_backend)
        self.dynamixel_worker = DynamixelWorker(dynamixel_worker)
        self.utensil_backend = UtensilBackend(utensil_backend)
        self.robot, self.plan, self.traj, self.clock = robot, plan, trajectory, clock
        self.monitor_config, self.rate_hz = monitor_config, rate_hz
        n_arm = robot.n_arm
        if device_process is None:
            # Real time: the devices leave the bridge's interpreter (the Dynamixel servos behind a
            # pseudo-terminal, as behind their USB serial adapter).
            device_process = isinstance(clock, MonotonicClock)
        if device_process and not isinstance(clock, MonotonicClock):
            raise ConfigError("device_process: the devices of a stepped-clock run are stepped by its clock, in this process")
        self.cal = nano25_like_calibration()
        self.ids = AtiIds()
        q0 = trajectory.q[0]
        self.devices: DeviceProcess | None = None
        self.runner: DeviceRunner | None = None
        self.dev_bus = None
        self.ft_sim: SimFtSensor | SimNetFt | None = None
        self.axes: list[SimOdriveAxis] | list[SimServo] = []
        self.arm: MujocoArm | UdpArm
        servos: list[SimServo] = []
        netft_link: tuple | None = None  # (udp port, tcp port, counts per force, counts per torque)
        self.monitor_bus: can.BusABC | None
        if device_process:
            check_wrench_source(ft_source, ft_tip_path_m)  # here: a bad source is the caller's ConfigError
            # A passive node that keeps every frame for the stop latency on the bus.
            self.monitor_bus = UdpBus() if bus_monitor else None
            inner = UdpBus(peers=[self.monitor_bus.port] if self.monitor_bus is not None else [])
            self.bridge_bus = FaultyBus(inner, clock, bus_fault)
            peers = (inner.port,) + ((self.monitor_bus.port,) if self.monitor_bus is not None else ())
            self.devices = DeviceProcess(DeviceSpec(robot.name, plan, tuple(float(v) for v in q0), ft_source, wall_at_m,
                                                    ft_tip_path_m, self.ft_backend, seed, peers, self.utensil_backend,
                                                    child_placement))
            inner.add_peer(self.devices.bus_port)
            self.arm = UdpArm(n_arm, self.devices.arm_port)
            self.axis_heartbeat_period_s = self.devices.heartbeat_period_s
            netft_link = self.devices.netft
        else:
            ch = f"hil-{uuid.uuid4().hex[:8]}"
            self.dev_bus = loopback_bus(ch)
            # A passive node that keeps every frame for the stop latency on the bus. Each extra
            # node costs every sender a copy and a thread wake-up per frame, so it is optional.
            self.monitor_bus = loopback_bus(ch) if bus_monitor else None
            self.bridge_bus = FaultyBus(loopback_bus(ch), clock, bus_fault)
            if self.utensil_backend is UtensilBackend.DYNAMIXEL:
                servos = servo_pair((float(q0[n_arm]), float(q0[n_arm + 1])), t0_s=clock.now())
            dev = build_devices(robot, plan, q0, clock, ft_source, wall_at_m, ft_tip_path_m, self.ft_backend, seed,
                                self.cal, self.ids, axes=servos or None)
            self.arm, self.axes, self.ft_sim = dev.arm, dev.axes, dev.ft_sim
            self.axis_heartbeat_period_s = getattr(self.axes[0], "heartbeat_period_s", 0.0)
            if isinstance(dev.ft_sim, SimNetFt):
                netft_link = (dev.ft_sim.udp_port, dev.ft_sim.tcp_port, dev.ft_sim.cpf, dev.ft_sim.cpt)
            self.runner = DeviceRunner(self.dev_bus, dev.bus_nodes, clock)
        self._netft_link = netft_link
        self.session: SessionLog | None = None
        self.log_dir = Path(log_dir) if log_dir is not None else None
        if self.log_dir is not None:
            self.session = SessionLog(self.log_dir, self._header())
        self.endpoint = BusEndpoint(self.bridge_bus, [], log=self.session.can if self.session else None)
        self.ft: FtClient | NetFtClient
        self.utensil: UtensilClient | DynamixelUtensil | DynamixelUtensilProcess
        if self.utensil_backend is UtensilBackend.DYNAMIXEL and self.devices is not None:
            assert self.devices.dynamixel_port is not None  # the child made the servos' pty
            if self.dynamixel_worker is DynamixelWorker.PROCESS:
                self.utensil = DynamixelUtensilProcess(self.devices.dynamixel_port, clock, placement=child_placement,
                                                       **dynamixel_options(self.robot))
            else:
                self.utensil = DynamixelUtensil(open_port(self.devices.dynamixel_port), clock, worker=True,
                                                **dynamixel_options(self.robot))
        elif self.utensil_backend is UtensilBackend.DYNAMIXEL:
            # on the stepped clock the servos move in its time and the utensil is read at its ticks
            stepped = isinstance(clock, SimClock)
            self.utensil = DynamixelUtensil(fake_port_handler(servos, clock.now), clock, worker=not stepped,
                                            **dynamixel_options(self.robot))
            if stepped:
                clock.add_ticker(self.utensil.step)
        else:
            self.utensil = UtensilClient(self.endpoint.send, clock, send_many=self.endpoint.send_many)
        if netft_link is not None:
            self.ft = NetFtClient(("127.0.0.1", netft_link[0]), clock, calinfo_port=netft_link[1],
                                  counts_per_force=netft_link[2], counts_per_torque=netft_link[3],
                                  fault=datagram_fault)
            if self.session is not None:  # from the first datagram on: the tare's readings count too
                self.ft.log = self.session.datagram_log()
        else:
            self.ft = FtClient(self.bridge_bus, self.cal, clock, self.ids, send=self.endpoint.send)
        self.endpoint.clients = [c for c in (self.ft, self.utensil) if isinstance(c, FtClient | UtensilClient)]
        runner = self.runner
        if runner is not None and isinstance(clock, SimClock):
            clock.add_ticker(lambda t: runner.step(t))
        elif runner is not None:
            runner.start()

    def _header(self) -> dict:
        lim = self.robot.limits
        fin = lambda a: [None if not math.isfinite(v) else float(v) for v in a]  # noqa: E731
        return {"robot": self.robot.name, "rate_hz": self.rate_hz, "utensil": self.utensil_backend.value, "monitor": dataclasses.asdict(self.monitor_config), "skill": self.plan.skill, "plan": self.plan.to_dict(),
                "joints": list(self.robot.joints),
                "ft": ({"backend": FtBackend.ATI_CAN.value, "base_id": self.ids.base_id, "matrix": self.cal.matrix.tolist(),
                        "counts_per_force": self.cal.counts_per_force, "counts_per_torque": self.cal.counts_per_torque}
                       if self._netft_link is None else
                       {"backend": FtBackend.NETFT.value, "counts_per_force": self._netft_link[2],
                        "counts_per_torque": self._netft_link[3]}),
                "limits": {"position_min": fin(lim.position_min), "position_max": fin(lim.position_max),
                           "velocity": fin(lim.velocity)}}

    def start(self) -> None:
        """Arm the utensil, check the F/T board's counts per unit, tare it at rest."""
        # Utensil first: its arming waits for heartbeats (100 ms), longer than the F/T board's
        # host watchdog. The tare holds the utensil where it is after every reading: with the
        # devices in another process on a busy machine twenty readings can outlast the axes'
        # setpoint watchdogs (50 ms).
        hold = self.traj.q[0][self.robot.n_arm:]
        self.utensil.arm(hold)
        self.ft.check_counts()
        bias = self.ft.tare(n=20, between=lambda: self.utensil.set_position(hold, np.zeros(2)))
        if self.session is not None:
            self.session.write_file(TARE_FILE, {"bias_counts": bias.tolist()})

    def start_bus_fault(self, t_s: float) -> None:
        """Start the world's link fault (CAN frames, or the Net F/T's datagrams) at t_s."""
        if isinstance(self.ft, NetFtClient) and self.ft.fault is not None:
            self.ft.fault.t_fault_s = t_s
            return
        bus_fault = self.bridge_bus.fault
        if bus_fault is None:
            raise RuntimeError("bus fault: the HIL world was built without it")
        bus_fault.t_fault_s = t_s

    def apply_device_fault(self, name: str, t_s: float, spike_n: float) -> None:
        """Switch a simulated device into a fault, in this process or in the device process."""
        if self.devices is not None:
            self.devices.apply_fault(name, t_s, spike_n)
        else:
            apply_device_fault(name, self, t_s, spike_n)

    def close(self) -> None:
        if self.runner is not None:
            self.runner.stop()
        if isinstance(self.arm, UdpArm):
            self.arm.close()
        if isinstance(self.utensil, DynamixelUtensil | DynamixelUtensilProcess):
            self.utensil.close()  # before its servos' process: the port would vanish under its worker
        if self.devices is not None:
            self.devices.close()
        if isinstance(self.ft, NetFtClient):
            self.ft.close()
        if isinstance(self.ft_sim, SimNetFt):
            self.ft_sim.stop()
        self.endpoint.close()
        for b in (self.dev_bus, self.monitor_bus, self.bridge_bus):
            if b is not None:
                b.shutdown()

    def _monitor_frames(self) -> list[can.Message]:
        """Everything the passive monitor node has received so far, in receive order (drained)."""
        frames: list[can.Message] = []
        if self.monitor_bus is not None:
            m = self.monitor_bus.recv(0.0)
            while m is not None:
                frames.append(m)
                m = self.monitor_bus.recv(0.0)
        return frames

    def drain_monitor(self) -> int:
        """Discard what the passive monitor node has received so far (the setup's frames: the
        device process's heartbeats and the tare), so that its receive buffer holds the stream's;
        the number of frames discarded."""
        return len(self._monitor_frames())

    def stop_latency_ms(self, limit_n: float) -> float | None:
        """From the first over-``limit_n`` F/T reading on the bus to the next STOP frame, ms, both
        by their senders' time stamps (None when there is no such pair or no monitor node).
        Drains the passive monitor node."""
        if self.monitor_bus is None:
            return None
        if isinstance(self.ft, NetFtClient):
            return self._netft_stop_latency_ms(limit_n)
        frames = self._monitor_frames()
        # In the order they were sent (the senders' time stamps, one clock): the device process's
        # reply and the bridge's STOP reach this node by separate sends, and on a loaded machine
        # the STOP can be received first.
        frames.sort(key=lambda f: f.timestamp)
        r1 = None
        t_over = None
        for f in frames:
            op = self.ids.opcode_of(f.arbitration_id)
            if op == ati.OP_READ_SG and len(f.data) == 8:
                r1 = ati.decode_reply1(self.ids, f)
            elif op == ati.OP_READ_SG_2 and len(f.data) == 6 and r1 is not None and t_over is None:
                w = self.cal.wrench(ati.merge_gauges(r1, ati.decode_reply2(self.ids, f)), self.ft.bias)
                if np.linalg.norm(w[:3]) > limit_n:
                    t_over = f.timestamp
            elif f.arbitration_id == STOP_ID and t_over is not None:
                return (f.timestamp - t_over) * 1e3
        return None


    def _netft_stop_latency_ms(self, limit_n: float) -> float | None:
        """From the Net F/T client's first over-``limit_n`` reading (its receipt) to the next
        STOP frame on the CAN bus, ms; both on the system clock."""
        assert self.monitor_bus is not None and isinstance(self.ft, NetFtClient)
        t_over = next((t for t, f in list(self.ft.history) if f > limit_n), None)
        for m in self._monitor_frames():
            if m.arbitration_id == STOP_ID and t_over is not None and m.timestamp >= t_over:
                return (m.timestamp - t_over) * 1e3
        return None


@dataclass
class HilRun:
    """One run: the streamer's result plus the fault checks."""

    fault: str | None
    result: StreamResult
    fault_cycle: int | None = None
    stop_latency_ms: float | None = None
    checks: dict = field(default_factory=dict)
    log_dir: str | None = None
    tip_at_phase_stop_m: list = field(default_factory=list)

    def to_dict(self) -> dict:
        r = self.result
        return {"fault": self.fault, "cycles": r.cycles, "rate_hz": r.rate_hz,
                "jitter_p50_us": r.jitter_us(50), "jitter_p99_us": r.jitter_us(99),
                "jitter_max_us": float(r.lateness_us.max()) if r.cycles else 0.0,
                "deadline_misses": r.deadline_misses, "phase_stops": r.phase_stops,
                "safety_stops": r.safety_stop_records(),
                "stop_latency_ms": self.stop_latency_ms, "fault_cycle": self.fault_cycle,
                "flight_records": r.flight_records, "completed": r.completed, "checks": self.checks,
                "tip_at_phase_stop_m": self.tip_at_phase_stop_m, "log_dir": self.log_dir}


def prepare(robot_name: str, skill: str):
    """Robot, plan (the skill's representative food at the plate centre) and validation report."""
    import robots
    from robots.validation_cases import food_at, plan_skill

    robot = robots.load(robot_name)
    plan = plan_skill(skill, food_at(skill, 0.0, 0.0, 0.0), robot.plate)
    return robot, plan, robots.validate(robot, plan)


@dataclass(eq=False)
class _FaultTrigger:
    """The streamer's on_cycle: starts ``fault`` (if any) at the first cycle ``fault_at_s``
    after streaming started; ``fault_cycle`` is that cycle once it has come."""

    world: HilWorld
    fault: str | None
    fault_at_s: float
    fault_force_n: float
    t0: float | None = None
    fault_cycle: int | None = None

    def __call__(self, k: int, t: float) -> None:
        if self.t0 is None:
            self.t0 = t
        if self.fault is not None and self.fault_cycle is None and t - self.t0 >= self.fault_at_s - 1e-9:
            # Faults start at a cycle boundary, so "the cycle of the fault" is well defined
            # on a real clock too.
            self.fault_cycle = k
            if self.fault in BUS_FAULTS:
                self.world.start_bus_fault(t)
            else:
                self.world.apply_device_fault(self.fault, t, self.fault_force_n)


def run_once(robot, plan, trajectory, *, fault: str | None = None, fault_at_s: float = 0.3, rate_hz: float = 500.0,
             realtime: bool = False, ft_source="mujoco", wall_at_m: float | None = None, log_dir=None,
             max_duration_s: float = 60.0, monitor_config: MonitorConfig = MonitorConfig(), seed: int = 0,
             hold_after_s: float = 0.0, fault_force_n: float = 40.0, bus_monitor: bool = True,
             ft_tip_path_m: np.ndarray | None = None, ft_backend: FtBackend = FtBackend.ATI_CAN,
             utensil_backend: UtensilBackend = UtensilBackend.ODRIVE, device_process: bool | None = None,
             dynamixel_worker: DynamixelWorker = DynamixelWorker.PROCESS,
             child_placement: ChildPlacement = ChildPlacement(), busy_wait: bool = False) -> HilRun:
    """Run the plan once through the bridge against the simulated devices, optionally with one
    fault starting ``fault_at_s`` after streaming starts. ``ft_source``, ``wall_at_m`` and
    ``ft_tip_path_m``: the F/T simulator's wrench source (see :class:`HilWorld`); ``ft_backend``:
    the F/T link; ``utensil_backend``: the utensil's drives. With the Net F/T, the link faults (drop,
    delay, duplicate, corrupt, reorder) act on its datagrams; notifier_death stays on the CAN bus
    (the utensil's). ``device_process``: the simulated devices in a process of their own (default:
    in real time with the ODrive utensil; see :class:`HilWorld`); ``dynamixel_worker``: where the
    Dynamixel utensil's cycle runs and ``child_placement`` the CPUs and niceness of the bridge's
    child processes (see :class:`HilWorld`); ``busy_wait``: in real time, the bridge spins
    through its sleeps and waits instead of blocking (:class:`~hw_bridge.clock.BusyWaitClock`;
    for a bridge on a core of its own, normal scheduler).

    Raises:
        ConfigError: ``busy_wait`` without ``realtime``, or under a real-time scheduling policy."""
    ft_backend = FtBackend(ft_backend)
    if busy_wait and not realtime:
        raise ConfigError("busy_wait is for a real-time run (a stepped clock never waits)")
    if busy_wait:
        BusyWaitClock.check_scheduler()  # before any device starts
    clock = (BusyWaitClock() if busy_wait else MonotonicClock()) if realtime else SimClock()
    cfg = StreamConfig(rate_hz=rate_hz, max_duration_s=max_duration_s, hold_after_s=hold_after_s)
    on_datagrams = ft_backend is FtBackend.NETFT and fault in DATAGRAM_FAULTS
    world = HilWorld(robot, plan, trajectory, clock, ft_source, wall_at_m,
                     BusFault(fault, math.inf) if fault in BUS_FAULTS and not on_datagrams else None, seed, log_dir,
                     monitor_config, rate_hz, bus_monitor, ft_tip_path_m, ft_backend,
                     DatagramFault(fault, math.inf) if on_datagrams and fault is not None else None, utensil_backend,
                     device_process, dynamixel_worker, child_placement)
    try:
        lim = robot.limits
        executor = PlanExecutor(trajectory, phase_specs(plan, trajectory), lim.acceleration, lim.jerk, cfg.period_s)
        monitor = StopMonitor(monitor_config, lim.position_min, lim.position_max, lim.velocity)
        on_cycle = _FaultTrigger(world, fault, fault_at_s, fault_force_n)
        recorder = FlightRecorder(rate_hz)
        flight_dir = world.log_dir if world.log_dir is not None else None
        streamer = Streamer(executor, world.ft, world.utensil, world.arm, world.endpoint, monitor, clock, cfg,
                            world.session, recorder, flight_dir, on_cycle)
        # armed and tared last: streaming starts at once, before the utensil's watchdogs run out
        world.start()
        world.drain_monitor()
        res = streamer.run()
        # Stop receiving before counting: the log and the dispatcher then agree on every frame.
        world.endpoint.close()
        run = HilRun(fault, res, on_cycle.fault_cycle, log_dir=str(world.log_dir) if world.log_dir else None)
        if res.safety_stops:
            ph = plan.phases[res.safety_stops[0]["phase"]]
            run.stop_latency_ms = world.stop_latency_ms(ph.limit_force_n)
        run.tip_at_phase_stop_m = [tip_in_plate(robot, ps["q"]) for ps in res.phase_stops]
        run.checks = _checks(run, world, monitor_config, cfg)
        if world.session is not None:
            world.session.close(run.to_dict())
        return run
    finally:
        world.close()


def tip_in_plate(robot, q) -> list:
    """Tip position in the plate frame (3,) m for joints q (n,)."""
    return robot.plate.to_plate(robot.fk(np.asarray(q)).p[None])[0].tolist()


def _checks(run: HilRun, world: HilWorld, mc: MonitorConfig, cfg: StreamConfig) -> dict:
    r = run.result
    out: dict = {}
    if world.session is not None:
        out["cycles_logged"] = world.session.lines == r.cycles
        out["frames_logged"] = world.session.can.frames == world.endpoint.rx + world.endpoint.tx
    if run.fault is None:
        out["no_safety_stop"] = not r.safety_stops
        return out
    want = stop_causes(run.fault, world.ft_backend)
    got = r.safety_stops[0] if r.safety_stops else None
    out["safety_stop"] = got is not None
    out["cause"] = got is not None and got["cause"] in want
    if got is not None and run.fault_cycle is not None:
        window = detection_window_s(run.fault, mc, cfg.period_s, world.ft_backend)
        allowed = math.ceil(window / cfg.period_s - 1e-9) + 1
        if run.fault in ("utensil_heartbeat_loss", "utensil_fault"):
            allowed += math.ceil(world.axis_heartbeat_period_s / cfg.period_s)
        out["stop_cycles_after_fault"] = got["cycle"] - run.fault_cycle
        # Stopping before the fault was injected is a stop for another reason (in real time: the
        # machine stalled the loop), not the fault's.
        out["after_fault"] = got["cycle"] >= run.fault_cycle
        out["within_window"] = 0 <= got["cycle"] - run.fault_cycle <= allowed
    # the recorder keeps the last seconds in memory; it writes them only where there is a log
    # directory, so without one the check is not made (None), not passed
    out["flight_record"] = bool(r.flight_records) if world.log_dir is not None else None
    return out
