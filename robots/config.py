"""Robot configs: one TOML file per embodiment in ``robots/configs/``.

A config is a thin declarative description (robosuite-style): where the arm model comes from,
the arm joints in order, the flange, the utensil mount, joint limits, home, camera, table and
plate. Adding an embodiment is adding a config file (and, if new, its model), never code.

Every value is validated on load; errors name the file, the key and what is allowed. Safety
values (joint position/velocity/acceleration/jerk limits) have no defaults.
"""
from __future__ import annotations

import builtins
import dataclasses
import enum
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from skills import Plate

from .errors import RobotConfigError
from .transforms import Transform

#: The 2-DoF utensil's joints, in the order of its limits tables.
UTENSIL_JOINTS = ("utensil_pitch", "utensil_roll")

CONFIG_DIR = Path(__file__).parent / "configs"
MODEL_SOURCES = ("mjcf", "example-robot-data")
CAMERA_MOUNTS = ("fixed", "flange")
DH_CONVENTIONS = ("standard", "modified")


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, arrays of shape (n,) in rad, rad/s, rad/s^2, rad/s^3.

    Unlimited (continuous) joints have position bounds -inf/+inf.
    """

    position_min: np.ndarray
    position_max: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


@dataclass(frozen=True)
class CameraConfig:
    """A pinhole camera. Pose of the optical frame (z forward, x right, y down; ROS convention)
    relative to the base (``mount="fixed"``) or to the flange (``mount="flange"``)."""

    name: str
    mount: str
    pose: Transform
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix in pixels."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class DHTable:
    """A manufacturer's DH table used to check the model's forward kinematics.

    rows: (n, 4) of (theta_offset rad, d m, a m, alpha rad) per arm joint.
    standard: T_i = Rz(theta) Tz(d) Tx(a) Rx(alpha); modified (Craig): Rx(alpha) Tx(a) Rz(theta) Tz(d).
    theta_i = signs_i * q_i + theta_offset_i: signs (n,) of +1 / -1 (default all +1) where the
    model's joint turns the other way than the table's (a joint mapping, say so in ``source``).
    base: fixed transform applied before the first row; tool: after the last row.
    """

    convention: str
    rows: np.ndarray
    base: Transform
    tool: Transform
    source: str
    signs: np.ndarray | None = None


#: The F/T links the bridge speaks (``[devices] ft``) and the utensil drives' (``[devices] utensil``).
FT_DEVICES = ("ati_can", "netft")
UTENSIL_DEVICES = ("odrive", "dynamixel")
#: How the utensil's drives are commanded (``[devices] utensil_mode``).
UTENSIL_MODES = ("velocity", "position")


@dataclass(frozen=True)
class DevicesConfig:
    """``[devices]``: which links the hardware bridge uses for this robot's sensor and utensil.

    ft: "ati_can" (an ATI F/T OEM board on the CAN bus) or "netft" (an ATI Net F/T box, RDT
    over UDP at ``ft_address``:``ft_port``, calibration query on ``ft_calinfo_port``);
    utensil: "odrive" (two ODrive axes, CAN Simple) or "dynamixel" (two Dynamixel servos,
    Protocol 2.0 at 1 Mbps on ``utensil_port``), driven in ``utensil_mode`` "velocity" (FLAIR's)
    or "position" (the Dynamixels' extended position mode).
    """

    ft: str = "ati_can"
    ft_address: str = "192.168.1.1"
    ft_port: int = 49152
    ft_calinfo_port: int = 49151
    utensil: str = "odrive"
    utensil_port: str = "/dev/ttyUSB0"
    utensil_mode: str = "velocity"


class UtensilSpeed(enum.StrEnum):
    """Which speed limits of the utensil's wrist are in force (``[utensil] speed``).

    FLAIR: the caps FLAIR has fed people with (its wrist controller saturates at 0.8 rad/s pitch
    and 1.0 rad/s roll), the ``velocity`` of ``[utensil.limits]``; the default. DRIVE: the drives'
    own limit, ``drive_velocity`` (FLAIR's xacro gives its XC330 joints 8.4 rad/s), for a user who
    has checked that the bite and the person allow it.
    """

    FLAIR = "flair"
    DRIVE = "drive"


def parse_utensil_speed(v: UtensilSpeed | str) -> UtensilSpeed:
    """The :class:`UtensilSpeed` of ``v``.

    Raises:
        ValueError: not one of its values (the message lists them).
    """
    try:
        return UtensilSpeed(v)
    except ValueError:
        raise ValueError(f"utensil speed {v!r}; allowed: {', '.join(s.value for s in UtensilSpeed)}") from None


#: ``[utensil.limits] drive_velocity`` when a config does not give it, rad/s (pitch, roll): the
#: joint velocity of FLAIR's feeding_utensil.xacro (reference/kinematics.md section 5).
UTENSIL_DRIVE_VELOCITY_RAD_S = (8.4, 8.4)


@dataclass(frozen=True)
class RobotConfig:
    """Everything a config file says about one embodiment.

    ``utensil_limits`` hold the wrist speed in force (``utensil_speed``): the FLAIR caps
    (``utensil_caps_velocity``) or the drives' limit (``utensil_drive_velocity``); see
    :meth:`with_utensil_speed`.
    """

    name: str
    path: Path
    description: str
    model_source: str
    model_path: str
    drop_links: tuple[str, ...]
    arm_joints: tuple[str, ...]
    flange: str
    home: np.ndarray
    arm_limits: JointLimits
    utensil_mount: Transform
    utensil_limits: JointLimits
    camera: CameraConfig
    plate: Plate
    table_top_z: float
    table_center_xy: tuple[float, float]
    table_size_xy: tuple[float, float]
    collision_exclude: tuple[tuple[str, str], ...]
    dh: DHTable | None
    limits_source: str
    ik_posture_cost: float
    devices: DevicesConfig = DevicesConfig()
    utensil_speed: UtensilSpeed = UtensilSpeed.FLAIR
    utensil_caps_velocity: np.ndarray | None = None
    utensil_drive_velocity: np.ndarray | None = None

    def with_utensil_speed(self, speed: UtensilSpeed | str) -> RobotConfig:
        """This config with the wrist's speed limits ``speed`` in force.

        Raises:
            ValueError: a speed that is not one of :class:`UtensilSpeed`'s values.
        """
        speed = parse_utensil_speed(speed)
        v = self.utensil_drive_velocity if speed is UtensilSpeed.DRIVE else self.utensil_caps_velocity
        if v is None:
            return dataclasses.replace(self, utensil_speed=speed)
        return dataclasses.replace(self, utensil_speed=speed,
                                   utensil_limits=dataclasses.replace(self.utensil_limits, velocity=np.array(v, float)))


class _Reader:
    """Typed access to a TOML table with errors that name the file and the key.

    (Annotations after the method ``str`` spell the type ``builtins.str``: in the class body the
    name is the method.)
    """

    def __init__(self, path: Path, data: dict, prefix: str = ""):
        self.path, self.data, self.prefix = path, data, prefix

    def _key(self, k: str) -> str:
        return f"{self.prefix}.{k}" if self.prefix else k

    def err(self, k: str, problem: str) -> RobotConfigError:
        return RobotConfigError(str(self.path), self._key(k), problem)

    def has(self, k: str) -> bool:
        return k in self.data

    def table(self, k: str, required: bool = True) -> _Reader:
        v = self.data.get(k)
        if v is None:
            if required:
                raise self.err(k, "missing table; it is required")
            return _Reader(self.path, {}, self._key(k))
        if not isinstance(v, dict):
            raise self.err(k, f"must be a table, got {type(v).__name__}")
        return _Reader(self.path, v, self._key(k))

    def str(self, k: str, default: str | None = None, allowed: tuple[str, ...] | None = None) -> str:
        v = self.data.get(k, default)
        if v is None:
            raise self.err(k, "missing; it is required (a string)")
        if not isinstance(v, str):
            raise self.err(k, f"must be a string, got {v!r}")
        if allowed is not None and v not in allowed:
            raise self.err(k, f"= {v!r} is not allowed; allowed: {', '.join(allowed)}")
        return v

    def num(self, k: builtins.str, default: float | None = None, lo: float = -math.inf, hi: float = math.inf) -> float:
        v = self.data.get(k, default)
        if v is None:
            raise self.err(k, "missing; it is required (a number)")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
            raise self.err(k, f"must be a number, got {v!r}")
        if not lo <= v <= hi:
            raise self.err(k, f"= {v} is outside the allowed range [{lo}, {hi}]")
        return float(v)

    def vec(self, k: builtins.str, n: int | None = None, default: list | None = None, positive: bool = False,
            allow_inf: bool = False) -> np.ndarray:
        v = self.data.get(k, default)
        if v is None:
            raise self.err(k, f"missing; it is required (a list of {n if n else 'N'} numbers)")
        if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise self.err(k, f"must be a list of numbers, got {v!r}")
        a = np.array(v, dtype=float)
        if n is not None and a.shape != (n,):
            raise self.err(k, f"must have {n} values (one per joint/axis), got {len(v)}")
        if np.any(np.isnan(a)) or (not allow_inf and np.any(~np.isfinite(a))):
            raise self.err(k, f"has a non-finite value: {v!r}" + ("" if allow_inf else " (inf is only allowed for position limits)"))
        if positive and np.any(a <= 0):
            raise self.err(k, f"values must be > 0, got {v!r}")
        return a

    def strs(self, k: builtins.str, default: list | None = None) -> tuple[builtins.str, ...]:
        v = self.data.get(k, default)
        if v is None:
            raise self.err(k, "missing; it is required (a list of strings)")
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise self.err(k, f"must be a list of strings, got {v!r}")
        return tuple(v)

    def transform(self, k: builtins.str, required: bool = True) -> Transform:
        """A transform written as {xyz, rpy_deg} or a list of them applied in order."""
        v = self.data.get(k)
        if v is None:
            if required:
                raise self.err(k, "missing; it is required ({xyz = [..], rpy_deg = [..]} or a list of them)")
            return Transform.identity()
        items = v if isinstance(v, list) else [v]
        out = Transform.identity()
        for i, item in enumerate(items):
            if not isinstance(item, dict):
                raise self.err(k, f"entry {i} must be a table with xyz and/or rpy_deg, got {item!r}")
            unknown = set(item) - {"xyz", "rpy_deg"}
            if unknown:
                raise self.err(k, f"entry {i} has unknown keys {sorted(unknown)}; allowed: xyz, rpy_deg")
            sub = _Reader(self.path, item, f"{self._key(k)}[{i}]")
            xyz = sub.vec("xyz", 3, default=[0.0, 0.0, 0.0])
            rpy = sub.vec("rpy_deg", 3, default=[0.0, 0.0, 0.0])
            out = out @ Transform.from_xyz_rpy(xyz, np.deg2rad(rpy))
        return out

    def check_known(self, allowed: set[builtins.str]) -> None:
        """Reject typos: robosuite's silent **kwargs sinks are what we avoid."""
        unknown = sorted(set(self.data) - allowed)
        if unknown:
            where = f"[{self.prefix}]" if self.prefix else "top level"
            raise RobotConfigError(str(self.path), self.prefix or "<root>",
                                   f"unknown keys {unknown} at {where}; allowed: {', '.join(sorted(allowed))}")


def _limits(r: _Reader, names: Sequence[str]) -> JointLimits:
    """The limits table of the joints ``names`` (their order); messages name the joint."""
    n = len(names)
    pmin = r.vec("position_min", n, allow_inf=True)
    pmax = r.vec("position_max", n, allow_inf=True)
    bad = np.nonzero(pmin >= pmax)[0]
    if bad.size:
        i = int(bad[0])
        raise r.err("position_min", f"joint {names[i]} (entry {i + 1} of {n}): position_min {pmin[i]} "
                                    f"must be below position_max {pmax[i]}")
    return JointLimits(pmin, pmax, r.vec("velocity", n, positive=True), r.vec("acceleration", n, positive=True),
                       r.vec("jerk", n, positive=True))


def _look_at(eye: np.ndarray, target: np.ndarray, r: _Reader) -> Transform:
    """Optical frame at ``eye`` looking at ``target`` (z forward, x right, y down; image up = +z)."""
    z = target - eye
    if np.linalg.norm(z) < 1e-6:
        raise r.err("look_at", "must differ from the camera position")
    z = z / np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-6:  # looking straight down: image x along base +y... pick base -y
        x = np.array([0.0, -1.0, 0.0])
    x = x / np.linalg.norm(x)
    return Transform(np.column_stack([x, np.cross(z, x), z]), np.asarray(eye, dtype=float))


def load_config(path: str | Path) -> RobotConfig:
    """Read and validate one robot config file.

    Raises:
        RobotConfigError: malformed TOML, a missing key, a wrong type or value.
        FileNotFoundError: the file does not exist.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise RobotConfigError(str(path), "<toml>", f"is not valid TOML: {e}") from None
    r = _Reader(path, data)
    r.check_known({"name", "description", "model", "arm", "limits", "utensil", "camera", "plate", "table",
                   "collision", "dh", "ik", "devices"})
    name = r.str("name")
    if name != path.stem:
        raise r.err("name", f"= {name!r} must equal the file name {path.stem!r}")
    m = r.table("model")
    m.check_known({"source", "path", "drop_links"})
    source = m.str("source", allowed=MODEL_SOURCES)
    arm = r.table("arm")
    arm.check_known({"joints", "flange", "home"})
    joints = arm.strs("joints")
    if not 3 <= len(joints) <= 8:
        raise arm.err("joints", f"has {len(joints)} joints; an arm has 3 to 8")
    if len(set(joints)) != len(joints):
        raise arm.err("joints", f"lists a joint twice: {list(joints)}")
    n = len(joints)
    lim = r.table("limits")
    lim.check_known({"position_min", "position_max", "velocity", "acceleration", "jerk", "source"})
    arm_limits = _limits(lim, joints)
    home = arm.vec("home", n)
    out = np.nonzero((home < arm_limits.position_min) | (home > arm_limits.position_max))[0]
    if out.size:
        i = int(out[0])
        raise arm.err("home", f"joint {joints[i]} home {home[i]} is outside its limits "
                              f"[{arm_limits.position_min[i]}, {arm_limits.position_max[i]}]")
    ut = r.table("utensil")
    ut.check_known({"mount", "limits", "speed"})
    ul = ut.table("limits")
    ul.check_known({"position_min", "position_max", "velocity", "drive_velocity", "acceleration", "jerk", "source"})
    utensil_limits = _limits(ul, UTENSIL_JOINTS)
    caps = utensil_limits.velocity
    drive = (ul.vec("drive_velocity", 2, positive=True) if ul.has("drive_velocity")
             else np.array(UTENSIL_DRIVE_VELOCITY_RAD_S))
    slower = np.nonzero(drive < caps)[0]
    if slower.size:
        i = int(slower[0])
        raise ul.err("drive_velocity", f"joint {UTENSIL_JOINTS[i]}: the drive's limit {drive[i]} rad/s is below the "
                                       f"cap in velocity ({caps[i]} rad/s); the drives are the faster of the two")
    utensil_speed = UtensilSpeed(ut.str("speed", default=UtensilSpeed.FLAIR.value,
                                        allowed=tuple(v.value for v in UtensilSpeed)))
    cam = r.table("camera")
    cam.check_known({"name", "mount", "pose", "look_at", "width", "height", "fx", "fy", "cx", "cy", "model"})
    cam_pose = cam.transform("pose")
    if cam.has("look_at"):
        cam_pose = _look_at(cam_pose.p, cam.vec("look_at", 3), cam)
    camera = CameraConfig(
        name=cam.str("name", default="camera"),
        mount=cam.str("mount", allowed=CAMERA_MOUNTS),
        pose=cam_pose,
        width=int(cam.num("width", lo=16, hi=8192)),
        height=int(cam.num("height", lo=16, hi=8192)),
        fx=cam.num("fx", lo=1.0),
        fy=cam.num("fy", lo=1.0),
        cx=cam.num("cx", lo=0.0),
        cy=cam.num("cy", lo=0.0),
    )
    pl = r.table("plate")
    pl.check_known({"center", "yaw_deg", "radius", "rim_height"})
    plate = Plate(
        radius_m=pl.num("radius", lo=0.03, hi=0.5),
        rim_height_m=pl.num("rim_height", lo=0.0, hi=0.1),
        center_m=tuple(pl.vec("center", 3)),
        yaw_rad=math.radians(pl.num("yaw_deg", default=0.0)),
    )
    tb = r.table("table")
    tb.check_known({"top_z", "center", "size"})
    table_top_z = tb.num("top_z")
    if table_top_z > plate.center_m[2]:
        raise tb.err("top_z", f"= {table_top_z} is above the plate surface z = {plate.center_m[2]}")
    col = r.table("collision", required=False)
    col.check_known({"exclude"})
    exclude_raw = col.data.get("exclude", [])
    if not isinstance(exclude_raw, list) or not all(
        isinstance(p, list) and len(p) == 2 and all(isinstance(s, str) for s in p) for p in exclude_raw
    ):
        raise col.err("exclude", f"must be a list of [body, body] pairs, got {exclude_raw!r}")
    dh = None
    if r.has("dh"):
        d = r.table("dh")
        d.check_known({"convention", "rows", "base", "tool", "source", "signs"})
        rows = d.data.get("rows")
        if not isinstance(rows, list) or len(rows) != n or not all(isinstance(x, list) and len(x) == 4 for x in rows):
            raise d.err("rows", f"must be {n} rows of [theta_offset_rad, d_m, a_m, alpha_rad], got {rows!r}")
        signs = d.data.get("signs")
        if signs is not None and (not isinstance(signs, list) or len(signs) != n or any(x not in (1, -1) for x in signs)):
            raise d.err("signs", f"must be {n} values of 1 or -1 (one per arm joint), got {signs!r}")
        dh = DHTable(d.str("convention", allowed=DH_CONVENTIONS), np.array(rows, dtype=float),
                     d.transform("base", required=False), d.transform("tool", required=False),
                     d.str("source"), None if signs is None else np.array(signs, dtype=float))
    ik = r.table("ik", required=False)
    ik.check_known({"posture_cost"})
    dv = r.table("devices", required=False)
    dv.check_known({"ft", "ft_address", "ft_port", "ft_calinfo_port", "utensil", "utensil_port", "utensil_mode"})
    d0 = DevicesConfig()
    devices = DevicesConfig(
        ft=dv.str("ft", default=d0.ft, allowed=FT_DEVICES),
        ft_address=dv.str("ft_address", default=d0.ft_address),
        ft_port=int(dv.num("ft_port", default=d0.ft_port, lo=1, hi=65535)),
        ft_calinfo_port=int(dv.num("ft_calinfo_port", default=d0.ft_calinfo_port, lo=1, hi=65535)),
        utensil=dv.str("utensil", default=d0.utensil, allowed=UTENSIL_DEVICES),
        utensil_port=dv.str("utensil_port", default=d0.utensil_port),
        utensil_mode=dv.str("utensil_mode", default=d0.utensil_mode, allowed=UTENSIL_MODES),
    )
    return RobotConfig(
        name=name,
        path=path,
        description=r.str("description", default=""),
        model_source=source,
        model_path=m.str("path"),
        drop_links=m.strs("drop_links", default=[]),
        arm_joints=joints,
        flange=arm.str("flange"),
        home=home,
        arm_limits=arm_limits,
        utensil_mount=ut.transform("mount"),
        utensil_limits=utensil_limits,
        camera=camera,
        plate=plate,
        table_top_z=table_top_z,
        table_center_xy=tuple(tb.vec("center", 2)),
        table_size_xy=tuple(tb.vec("size", 2, positive=True)),
        collision_exclude=tuple((a, b) for a, b in exclude_raw),
        dh=dh,
        limits_source=lim.str("source"),
        ik_posture_cost=ik.num("posture_cost", default=1e-2, lo=0.0),
        devices=devices,
        utensil_caps_velocity=caps.copy(),
        utensil_drive_velocity=drive,
    ).with_utensil_speed(utensil_speed)


def config_paths() -> dict[str, Path]:
    """Robot name -> config path for every config shipped in ``robots/configs``."""
    return {p.stem: p for p in sorted(CONFIG_DIR.glob("*.toml"))}
