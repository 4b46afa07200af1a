"""The ``Robot`` type: one embodiment's config plus its compiled MuJoCo model."""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from skills import Plate

from .config import UTENSIL_JOINTS, JointLimits, RobotConfig, UtensilSpeed, config_paths, load_config, parse_utensil_speed
from .errors import RobotError, UnknownRobotError
from .model import ENV_BITS, TINE_GEOMS, build_model
from .transforms import Transform


class Robot:
    """An embodiment: arm + 2-DoF utensil in MuJoCo, world frame = robot base frame.

    Attributes:
        name: the config's name.
        config: the validated :class:`~robots.config.RobotConfig`.
        model: ``mujoco.MjModel`` of arm + utensil + table + plate + camera.
        arm_joints: arm joint names, base to flange.
        utensil_joints: ``("utensil_pitch", "utensil_roll")``.
        joints: arm joints then utensil joints: the order of every joint vector in robots.
        limits: :class:`JointLimits` over ``joints`` (arm limits then utensil limits).
    """

    utensil_joints: tuple[str, str] = UTENSIL_JOINTS

    def __init__(self, config: RobotConfig, model: mujoco.MjModel | None = None):
        self.config = config
        self.name = config.name
        self.model = model if model is not None else build_model(config)
        self.arm_joints = tuple(config.arm_joints)
        self.joints = self.arm_joints + self.utensil_joints
        m = self.model
        ids = [m.joint(j).id for j in self.joints]
        #: qpos / dof addresses of ``joints`` (all hinge joints: one of each).
        self.qpos_idx = np.array([m.jnt_qposadr[i] for i in ids])
        self.dof_idx = np.array([m.jnt_dofadr[i] for i in ids])
        al, ul = config.arm_limits, config.utensil_limits
        cat = lambda a, b: np.concatenate([a, b])  # noqa: E731
        self.limits = JointLimits(
            cat(al.position_min, ul.position_min), cat(al.position_max, ul.position_max),
            cat(al.velocity, ul.velocity), cat(al.acceleration, ul.acceleration), cat(al.jerk, ul.jerk),
        )
        self.home = np.concatenate([config.home, [0.0, 0.0]])
        self.site_flange = m.site("flange").id
        self.site_tip = m.site("fork_tip").id
        self.site_ft = m.site("ft_sensor").id
        env = {i for i in range(m.ngeom) if (m.geom_contype[i], m.geom_conaffinity[i]) == ENV_BITS}
        self.geoms_table = {m.geom("table").id}
        self.geoms_plate = env - self.geoms_table
        self.geoms_tines = {m.geom(g).id for g in TINE_GEOMS}
        utensil_body = m.body("utensil_base").id
        self.geoms_utensil = {i for i in range(m.ngeom) if self._under(m.geom_bodyid[i], utensil_body)}
        self.geoms_utensil.add(m.geom("utensil_adapter_col").id) if "utensil_adapter_col" in _names(m) else None
        self.geoms_arm = set(range(m.ngeom)) - env - self.geoms_utensil

    def _under(self, body: int, ancestor: int) -> bool:
        m = self.model
        while body > 0:
            if body == ancestor:
                return True
            body = m.body_parentid[body]
        return False

    @property
    def plate(self) -> Plate:
        """The plate as placed by the config (its pose is the plate frame in the base frame)."""
        return self.config.plate

    @property
    def n_arm(self) -> int:
        return len(self.arm_joints)

    def qpos(self, q: np.ndarray) -> np.ndarray:
        """Joint vector over ``joints`` (n,) -> full MuJoCo qpos (nq,)."""
        out = np.zeros(self.model.nq)
        out[self.qpos_idx] = q
        return out

    def fk(self, q: np.ndarray, site: str = "fork_tip") -> Transform:
        """Pose of a site (``fork_tip``, ``flange``, ``ft_sensor``) in the base frame for joints q (n,)."""
        d = mujoco.MjData(self.model)
        d.qpos[:] = self.qpos(q)
        mujoco.mj_kinematics(self.model, d)
        s = self.model.site(site).id
        return Transform(d.site_xmat[s].reshape(3, 3).copy(), d.site_xpos[s].copy())

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, arm_joints={len(self.arm_joints)}, nq={self.model.nq})"


def _names(m: mujoco.MjModel) -> set[str]:
    return {m.geom(i).name for i in range(m.ngeom)}


def available() -> list[str]:
    """Names of every robot config shipped in ``robots/configs``."""
    return list(config_paths())


@dataclass(frozen=True)
class ConfigFailure:
    """A shipped robot config that did not load: its name, file and why (the error's message)."""

    name: str
    path: Path
    error: str


def load_available() -> tuple[list[Robot], list[ConfigFailure]]:
    """Every shipped robot that loads, and the configs that do not (one broken config must not
    hide the others from a listing or a validation matrix).

    Returns:
        (robots in :func:`available` order, failures in the same order).
    """
    ok, bad = [], []
    for name, path in config_paths().items():
        try:
            ok.append(load(name))
        except (RobotError, ValueError, OSError) as e:  # MuJoCo's own load errors are ValueErrors
            bad.append(ConfigFailure(name, path, f"{type(e).__name__}: {e}"))
    return ok, bad


@lru_cache(maxsize=16)
def _load_cached(path: str, mtime: float, speed: UtensilSpeed | None = None) -> Robot:
    config = load_config(path)
    return Robot(config if speed is None else config.with_utensil_speed(speed))


def load(name: str, utensil_speed: UtensilSpeed | str | None = None) -> Robot:
    """Load a robot by config name (see :func:`available`) or by a path to a config TOML.

    Args:
        utensil_speed: the wrist's speed limits in force (:class:`robots.config.UtensilSpeed`:
            "flair", FLAIR's caps of 0.8 / 1.0 rad/s, or "drive", the drives' own limit); None:
            the config's ``[utensil] speed`` (default "flair"). Plans are timed within them and
            the bridge stops on a setpoint beyond them.

    Raises:
        UnknownRobotError: no config of that name; the message lists the available robots.
        RobotConfigError / ModelFileError: the config or a model file is broken.
        ValueError: an unknown ``utensil_speed``.
    """
    speed = None if utensil_speed is None else parse_utensil_speed(utensil_speed)
    p = Path(name)
    if p.suffix == ".toml":
        if not p.is_file():
            raise FileNotFoundError(f"robot config {p} does not exist")
        return _load_cached(str(p.resolve()), p.stat().st_mtime, speed)
    paths = config_paths()
    if name not in paths:
        raise UnknownRobotError(f"unknown robot {name!r}; available: {', '.join(paths)}")
    return _load_cached(str(paths[name]), paths[name].stat().st_mtime, speed)

