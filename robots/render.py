"""Offscreen pictures of an arm executing a trajectory (MuJoCo's renderer, headless).

Needs a GL backend: ``MUJOCO_GL=egl`` (a GPU driver) or ``MUJOCO_GL=osmesa`` (software; Debian
package ``libosmesa6``). Without one, :class:`RenderUnavailable` says how to get one.
"""
from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from .errors import RobotError
from .robot import Robot
from .timing import JointTrajectory

HOW_TO_GET_GL = (
    "no offscreen GL backend: install one and select it, e.g. `apt-get install -y libosmesa6` "
    "and `export MUJOCO_GL=osmesa` (software), or `export MUJOCO_GL=egl` with a GPU driver"
)


class RenderUnavailable(RobotError):
    """MuJoCo could not open an offscreen GL context; the message says how to get one."""


def _renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    if os.environ.get("MUJOCO_GL", "").lower() not in ("egl", "osmesa"):
        raise RenderUnavailable(HOW_TO_GET_GL + f" (MUJOCO_GL is {os.environ.get('MUJOCO_GL')!r})")
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as e:  # the GL layer raises several types
        raise RenderUnavailable(f"{HOW_TO_GET_GL} ({type(e).__name__}: {e})") from None


def _camera(robot: Robot) -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    c = np.asarray(robot.plate.center_m)
    cam.lookat[:] = [c[0] * 0.6, c[1], c[2] + 0.25]
    cam.distance = 1.5
    cam.azimuth = 150.0
    cam.elevation = -25.0
    return cam


def render_frames(robot: Robot, traj: JointTrajectory, fps: float = 30.0, width: int = 640,
                  height: int = 480) -> list[np.ndarray]:
    """RGB frames (height, width, 3) uint8 of the trajectory at ``fps``."""
    rd = _renderer(robot.model, width, height)
    try:
        d = mujoco.MjData(robot.model)
        cam = _camera(robot)
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = 1  # collision geometry (group 3) is what these models show
        frames = []
        for t in np.arange(traj.t[0], traj.t[-1] + 1e-9, 1.0 / fps):
            q, _, _, _ = traj.sample(np.array([t]))
            d.qpos[robot.qpos_idx] = q[0]
            mujoco.mj_kinematics(robot.model, d)
            rd.update_scene(d, camera=cam, scene_option=opt)
            frames.append(rd.render().copy())
        return frames
    finally:
        rd.close()


def write_video(frames: list[np.ndarray], path: str | Path, fps: float = 30.0) -> Path:
    """Write frames as an MP4 (``.mp4``) or as numbered PNGs (a folder or a ``.png`` pattern)."""
    import cv2

    path = Path(path)
    if path.suffix.lower() == ".mp4":
        path.parent.mkdir(parents=True, exist_ok=True)
        h, w = frames[0].shape[:2]
        vw = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (w, h))
        if not vw.isOpened():
            raise RobotError(f"OpenCV cannot write {path}; write PNG frames instead (give a folder)")
        for f in frames:
            vw.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
        vw.release()
        return path
    folder = path if path.suffix == "" else path.parent
    folder.mkdir(parents=True, exist_ok=True)
    for i, f in enumerate(frames):
        cv2.imwrite(str(folder / f"frame_{i:04d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    return folder
