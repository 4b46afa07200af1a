"""Assemble the MuJoCo model of one embodiment: arm + utensil + table + plate + camera.

The arm comes from the config's model source: an MJCF file beside the config, or a URDF from
the example-robot-data package (its ``package://`` paths resolved, visuals dropped). MuJoCo reads
STL, OBJ and MSH meshes only: a collision mesh in another format trimesh reads (DAE, through
pycollada; PLY, GLB ...) is converted to STL once and kept in :func:`mesh_cache_dir`. The 2-DoF utensil (``models/utensil``) is
attached at the flange through the config's mount transform. The world frame is the robot base
frame.

Collision bits (contype / conaffinity): arm 1 / 7, utensil 2 / 5, environment 4 / 3 — so the
arm collides with itself, the utensil and the environment; the utensil with the arm and the
environment; nothing collides with itself inside the utensil or the environment.
"""
from __future__ import annotations

import hashlib
import math
import os
import re
import sysconfig
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from skills import fork

from .config import RobotConfig
from .errors import ModelFileError, RobotConfigError
from .transforms import Transform, rot_x

UTENSIL_XML = Path(__file__).parent / "models" / "utensil" / "utensil.xml"
ARM_BITS, UTENSIL_BITS, ENV_BITS = (1, 7), (2, 5), (4, 3)
TINE_GEOMS = tuple(f"tine_{i}" for i in range(fork.TINE_COUNT)) + ("utensil_head_col",)
PLATE_THICKNESS_M = 0.008
RIM_SEGMENTS = 24
RIM_WIDTH_M = 0.012
_PREFIX = "utensil__"


def example_robot_data_root() -> Path:
    """The ``share/example-robot-data/robots`` folder of the installed example-robot-data."""
    candidates = [Path(sysconfig.get_paths()[k]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
                  for k in ("purelib", "platlib")]
    for c in candidates:
        if c.is_dir():
            return c
    raise ModelFileError(
        "example-robot-data is not installed (looked in "
        + ", ".join(str(c) for c in candidates) + "); install it with `pip install example-robot-data`"
    )


#: Mesh formats MuJoCo reads itself.
MUJOCO_MESH_SUFFIXES = (".stl", ".obj", ".msh")
#: Environment variable naming the cache folder of converted meshes.
CACHE_ENV = "REPEAT_FEEDING_CACHE"


def mesh_cache_dir() -> Path:
    """Where converted meshes are kept: ``$REPEAT_FEEDING_CACHE/meshes``, else
    ``$XDG_CACHE_HOME/repeat-feeding/meshes`` (default ``~/.cache``)."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV]) / "meshes"
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "repeat-feeding" / "meshes"


def converted_mesh(src: Path) -> Path:
    """An STL copy of a mesh MuJoCo cannot read (converted on first use, then taken from the
    cache; the name carries a hash of the source's path, size and time, so an edited source is
    converted again).

    Raises:
        ModelFileError: the file is missing or trimesh cannot read it (a DAE needs pycollada).
    """
    src = Path(src)
    if not src.is_file():
        raise ModelFileError(f"mesh {src} does not exist")
    st = src.stat()
    key = hashlib.sha1(f"{src.resolve()}|{st.st_size}|{st.st_mtime_ns}".encode()).hexdigest()[:16]
    dst = mesh_cache_dir() / f"{src.stem}-{key}.stl"
    if dst.is_file():
        return dst
    import trimesh

    try:
        mesh = trimesh.load(str(src), force="mesh")
    except ImportError as e:
        raise ModelFileError(f"mesh {src}: trimesh needs {e.name or 'a reader'} for {src.suffix} files "
                             "(`pip install pycollada` for DAE)") from None
    except Exception as e:
        raise ModelFileError(f"mesh {src}: trimesh could not read it: {e}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ModelFileError(f"mesh {src}: no triangles in it")
    dst.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=dst.parent, suffix=".stl.part")
    os.close(fd)
    mesh.export(tmp, file_type="stl")
    os.replace(tmp, dst)  # another process converting the same mesh writes the same file
    return dst


def urdf_mesh_conversions(cfg: RobotConfig) -> list[tuple[Path, Path]]:
    """The (source, STL in the cache) pairs of a URDF config's collision meshes that MuJoCo
    cannot read; empty for an MJCF config."""
    if cfg.model_source != "example-robot-data":
        return []
    root = example_robot_data_root()
    text = re.sub(r"<visual\b.*?</visual>", "", (root / cfg.model_path).read_text(), flags=re.S)
    text = text.replace("package://example-robot-data/robots/", str(root) + "/")
    meshes = dict.fromkeys(re.findall(r'<mesh\s+filename="([^"]+)"', text))
    return [(Path(m), converted_mesh(Path(m))) for m in meshes if Path(m).suffix.lower() not in MUJOCO_MESH_SUFFIXES]


def _urdf_spec(cfg: RobotConfig) -> mujoco.MjSpec:
    root = example_robot_data_root()
    path = root / cfg.model_path
    if not path.is_file():
        raise ModelFileError(f"{cfg.path}: [model.path] URDF {path} does not exist")
    text = path.read_text()
    # Collision meshes are what we validate against; visuals are not needed.
    text = re.sub(r"<visual\b.*?</visual>", "", text, flags=re.S)
    text = text.replace("package://example-robot-data/robots/", str(root) + "/")
    for mesh in dict.fromkeys(re.findall(r'<mesh\s+filename="([^"]+)"', text)):
        if not Path(mesh).is_file():
            raise ModelFileError(f"{cfg.path}: mesh {mesh} referenced by {path.name} does not exist")
        if Path(mesh).suffix.lower() not in MUJOCO_MESH_SUFFIXES:
            try:
                stl = converted_mesh(Path(mesh))
            except ModelFileError as e:
                raise ModelFileError(f"{cfg.path}: {e}") from None
            text = text.replace(f'filename="{mesh}"', f'filename="{stl}"')
    for link in cfg.drop_links:
        if not re.search(rf'<link\s+name="{re.escape(link)}"', text):
            raise RobotConfigError(str(cfg.path), "model.drop_links", f"link {link!r} is not in {path.name}")
        text = re.sub(rf'<link\s+name="{re.escape(link)}"\s*/>', "", text)
        text = re.sub(rf'<link\s+name="{re.escape(link)}".*?</link>', "", text, flags=re.S)
        text = re.sub(rf'<joint\b[^>]*>(?:(?!</joint>).)*?<child\s+link="{re.escape(link)}"\s*/>.*?</joint>', "",
                      text, flags=re.S)
    # Any movable joint that is not an arm joint (e.g. gripper fingers) is welded.
    def weld(m: re.Match) -> str:
        name = m.group(1)
        return m.group(0) if name in cfg.arm_joints else m.group(0).replace(m.group(2), 'type="fixed"')
    text = re.sub(r'<joint\s+name="([^"]+)"\s+(type="(?:revolute|continuous|prismatic)")', weld, text)
    # Keep fixed links (flange, TCP) as bodies so their frames exist in the model.
    text = re.sub(r"(<robot\b[^>]*>)",
                  r'\1<mujoco><compiler fusestatic="false" discardvisual="true" strippath="false" balanceinertia="true"/></mujoco>',
                  text, count=1)
    try:
        return mujoco.MjSpec.from_string(text)
    except Exception as e:  # MuJoCo raises ValueError with its own parse message
        raise ModelFileError(f"{cfg.path}: MuJoCo could not load {path}: {e}") from None


def _arm_spec(cfg: RobotConfig) -> mujoco.MjSpec:
    if cfg.model_source == "mjcf":
        path = (cfg.path.parent / cfg.model_path).resolve()
        if not path.is_file():
            alt = (Path(__file__).parent / "models" / cfg.model_path).resolve()
            if not alt.is_file():
                raise ModelFileError(f"{cfg.path}: [model.path] MJCF {path} does not exist")
            path = alt
        try:
            return mujoco.MjSpec.from_file(str(path))
        except Exception as e:
            raise ModelFileError(f"{cfg.path}: MuJoCo could not load {path}: {e}") from None
    return _urdf_spec(cfg)


def _set_bits(geoms, bits: tuple[int, int]) -> None:
    for g in geoms:
        g.contype, g.conaffinity = bits


def _add_environment(spec: mujoco.MjSpec, cfg: RobotConfig) -> None:
    wb = spec.worldbody
    tx, ty = cfg.table_center_xy
    sx, sy = cfg.table_size_xy
    table = wb.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=[sx / 2, sy / 2, 0.02], pos=[tx, ty, cfg.table_top_z - 0.02],
                        rgba=[0.55, 0.42, 0.3, 1])
    plate = cfg.plate
    c = np.asarray(plate.center_m)
    R = plate.rotation()
    outer = plate.radius_m + RIM_WIDTH_M
    geoms = [table]
    geoms.append(wb.add_geom(name="plate_base", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                             size=[outer, PLATE_THICKNESS_M / 2, 0],
                             pos=c - [0, 0, PLATE_THICKNESS_M / 2], rgba=[0.92, 0.92, 0.9, 1]))
    # The rim: a ring of boxes standing on the plate's edge (the paper's silicone plate wall).
    seg_len = 2 * math.pi * (plate.radius_m + RIM_WIDTH_M / 2) / RIM_SEGMENTS * 1.05
    for k in range(RIM_SEGMENTS):
        a = 2 * math.pi * k / RIM_SEGMENTS + plate.yaw_rad
        r = plate.radius_m + RIM_WIDTH_M / 2
        pos = c + np.array([r * math.cos(a), r * math.sin(a), plate.rim_height_m / 2])
        quat = [math.cos(a / 2), 0, 0, math.sin(a / 2)]
        if plate.rim_height_m > 0:
            geoms.append(wb.add_geom(name=f"plate_rim_{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                     size=[RIM_WIDTH_M / 2, seg_len / 2, plate.rim_height_m / 2],
                                     pos=pos, quat=quat, rgba=[0.85, 0.88, 0.95, 1]))
    _set_bits(geoms, ENV_BITS)
    wb.add_site(name="plate_frame", pos=c, quat=Transform(R, c).quat, size=[0.005, 0, 0])
    wb.add_light(name="top", pos=[c[0], c[1], c[2] + 1.5], dir=[0, 0, -1])


def _add_camera(spec: mujoco.MjSpec, cfg: RobotConfig) -> None:
    cam = cfg.camera
    # Config poses are optical frames (z forward, y down); MuJoCo cameras look along -z, y up.
    R = cam.pose.R @ rot_x(math.pi)
    parent = spec.worldbody if cam.mount == "fixed" else spec.body(cfg.flange)
    c = parent.add_camera(name=cam.name, pos=cam.pose.p, quat=Transform(R, cam.pose.p).quat)
    c.resolution = [cam.width, cam.height]
    c.sensor_size = [cam.width * 1e-6, cam.height * 1e-6]  # 1 um pixels; focal lengths in the same unit
    c.focal_length = [cam.fx * 1e-6, cam.fy * 1e-6]
    c.principal_length = [(cam.cx - cam.width / 2) * 1e-6, (cam.cy - cam.height / 2) * 1e-6]


def _add_fork(utensil: mujoco.MjSpec) -> None:
    """The fork's neck, head bar and tines on the roll link, from the one fork geometry
    (:mod:`skills.fork`, tip frame) placed at the utensil's ``fork_tip`` site."""
    tip = utensil.site("fork_tip")
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, np.asarray(tip.quat, dtype=float))
    R = flat.reshape(3, 3)
    p0 = np.asarray(tip.pos, dtype=float)

    def at(p) -> np.ndarray:
        return p0 + R @ np.asarray(p, dtype=float)

    roll = utensil.body("utensil_roll_link")
    capsule = mujoco.mjtGeom.mjGEOM_CAPSULE
    nk = fork.neck()
    roll.add_geom(name="utensil_neck_col", type=capsule, fromto=np.concatenate([at(nk.a_m), at(nk.b_m)]),
                  size=[nk.radius_m, 0, 0])
    bar = fork.head_bar()
    roll.add_geom(name="utensil_head_col", type=mujoco.mjtGeom.mjGEOM_BOX, pos=at(bar.center_m),
                  quat=np.asarray(tip.quat, dtype=float), size=list(bar.half_m))
    for i, t in enumerate(fork.tines()):
        roll.add_geom(name=f"tine_{i}", type=capsule, fromto=np.concatenate([at(t.a_m), at(t.b_m)]),
                      size=[t.radius_m, 0, 0])


def build_spec(cfg: RobotConfig) -> mujoco.MjSpec:
    """The uncompiled model of one embodiment (arm + utensil + table + plate + camera)."""
    spec = _arm_spec(cfg)
    spec.modelname = cfg.name
    spec.compiler.autolimits = True
    spec.option.timestep = 0.002
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    joint_names = {j.name for j in spec.joints}
    for j in cfg.arm_joints:
        if j not in joint_names:
            hint = (" (a joint the URDF declares fixed is merged into its parent link when MuJoCo loads it, "
                    "so it is no joint here)" if cfg.model_source == "example-robot-data" else "")
            raise RobotConfigError(str(cfg.path), "arm.joints",
                                   f"joint {j!r} is not in the model; it has: {', '.join(sorted(joint_names))}{hint}")
    _set_bits(spec.geoms, ARM_BITS)
    flange = spec.body(cfg.flange)
    if flange is None:
        raise RobotConfigError(str(cfg.path), "arm.flange",
                               f"body {cfg.flange!r} is not in the model; bodies: {', '.join(b.name for b in spec.bodies if b.name)}")
    flange.add_site(name="flange", size=[0.006, 0, 0], rgba=[0, 1, 0, 1])
    mount = cfg.utensil_mount
    # The adapter between flange and utensil (gripper / F/T stack): a capsule along the mount.
    if np.linalg.norm(mount.p) > 1e-3:
        g = flange.add_geom(name="utensil_adapter_col", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                            fromto=np.concatenate([mount.p * 0.15, mount.p * 0.9]), size=[0.03, 0, 0],
                            rgba=[0.3, 0.3, 0.35, 1])
        g.contype, g.conaffinity = UTENSIL_BITS
    if not UTENSIL_XML.is_file():
        raise ModelFileError(f"utensil model {UTENSIL_XML} does not exist")
    utensil = mujoco.MjSpec.from_file(str(UTENSIL_XML))
    _add_fork(utensil)
    frame = flange.add_frame(pos=mount.p, quat=mount.quat)
    # Attach under a temporary prefix (MuJoCo warns about empty prefixes), then restore the
    # utensil's own names: the contract names are utensil_pitch, utensil_roll, fork_tip.
    frame.attach_body(utensil.body("utensil_base"), _PREFIX, "")
    for group in (spec.bodies, spec.joints, spec.geoms, spec.sites):
        for el in group:
            if el.name.startswith(_PREFIX):
                el.name = el.name[len(_PREFIX):]
    _add_environment(spec, cfg)
    _add_camera(spec, cfg)
    for a, b in cfg.collision_exclude:
        for name in (a, b):
            if spec.body(name) is None:
                raise RobotConfigError(str(cfg.path), "collision.exclude", f"body {name!r} is not in the model")
        spec.add_exclude(bodyname1=a, bodyname2=b)
    return spec


def build_model(cfg: RobotConfig) -> mujoco.MjModel:
    """Compile the model of one embodiment; adds keyframe ``home``."""
    spec = build_spec(cfg)
    model = spec.compile()
    qpos = np.zeros(model.nq)
    for name, v in zip(cfg.arm_joints, cfg.home, strict=True):
        qpos[model.jnt_qposadr[model.joint(name).id]] = v
    spec.add_key(name="home", qpos=qpos)
    return spec.compile()
