"""Render on demand: depth and RGB from particles through a pinhole camera, no GL.

Depth by splatting: every particle is a disc of radius ``radius_m`` facing the camera; a
pixel keeps the nearest disc (z-buffer). RGB is the colour of the particle that won the pixel
(Real2Sim sets particle colours from the real image). When the scene has a plate, rays that
miss every particle return the plate's top plane inside its rim (light grey) so that the
depth image looks like the real camera's. Camera axes are OpenCV's: x right, y down, z forward.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skills.geometry import matrix_from_quat, quat_from_matrix

PLATE_RGB = (0.92, 0.92, 0.90)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    Attributes:
        width, height: image size, px.
        fx, fy, cx, cy: intrinsics, px.
        position_m: (3,) optical centre in the scene frame, m.
        quat: (4,) camera-to-scene rotation (w, x, y, z), OpenCV axes.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    position_m: tuple[float, float, float]
    quat: tuple[float, float, float, float]

    @staticmethod
    def look_at(eye, target, up=(0.0, 1.0, 0.0), width: int = 128, height: int = 128, fov_deg: float = 60.0) -> Camera:
        """A camera at ``eye`` (m) looking at ``target`` with ``up`` roughly image-up."""
        eye, target, up = (np.asarray(a, dtype=float) for a in (eye, target, up))
        z = target - eye
        z /= np.linalg.norm(z)
        x = np.cross(z, -up)  # image x to the right when up is image-up (y down)
        if np.linalg.norm(x) < 1e-9:
            raise ValueError("up is parallel to the viewing direction")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        q = quat_from_matrix(np.column_stack([x, y, z]))
        f = 0.5 * width / math.tan(math.radians(fov_deg) / 2)
        return Camera(width, height, f, f, (width - 1) / 2, (height - 1) / 2, (float(eye[0]), float(eye[1]), float(eye[2])),
                      (float(q[0]), float(q[1]), float(q[2]), float(q[3])))

    def project(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Scene points (N, 3) -> pixel u (N,), v (N,), depth z (N,) m along the optical axis."""
        R = matrix_from_quat(np.asarray(self.quat))
        pc = (np.asarray(points_m, dtype=float) - np.asarray(self.position_m)) @ R
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * pc[:, 0] / z + self.cx
            v = self.fy * pc[:, 1] / z + self.cy
        return u, v, z


def _plate_background(scene, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    depth = np.zeros((cam.height, cam.width), np.float32)
    rgb = np.zeros((cam.height, cam.width, 3), np.float32)
    if scene.plate is None:
        return rgb, depth
    R = matrix_from_quat(np.asarray(cam.quat))
    vv, uu = np.mgrid[0:cam.height, 0:cam.width]
    rays_c = np.stack([(uu - cam.cx) / cam.fx, (vv - cam.cy) / cam.fy, np.ones_like(uu, dtype=float)], -1)
    rays = rays_c @ R.T  # scene-frame directions with unit optical-axis component
    o = np.asarray(cam.position_m)
    c = np.asarray(scene.plate.center_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (c[2] - o[2]) / rays[..., 2]  # ray parameter = depth along the optical axis
    hit = o + s[..., None] * rays
    inside = (s > 0) & (np.hypot(hit[..., 0] - c[0], hit[..., 1] - c[1]) <= scene.plate.plate.radius_m)
    depth[inside] = s[inside]
    rgb[inside] = PLATE_RGB
    return rgb, depth


def particle_spacing(scene) -> float | None:
    """Mean rest spacing of a scene's particles (cube root of their rest volumes), m; None
    for a scene without particles."""
    if not scene._vol:
        return None
    return float(np.mean(np.cbrt(np.concatenate(scene._vol))))


def render(scene, camera: Camera, copy: int = 0, radius_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Render one copy of a scene.

    Args:
        scene: an :class:`mpm.Scene`.
        camera: the :class:`Camera`.
        copy: which batched copy.
        radius_m: splat radius, m; None -> 0.75 x the mean particle spacing.
    Returns:
        rgb (H, W, 3) uint8 and depth (H, W) float32, m along the optical axis (0 = no return).
    """
    rgb, depth, _ = render_indexed(scene, camera, copy=copy, radius_m=radius_m)
    return rgb, depth


def render_indexed(scene, camera: Camera, copy: int = 0,
                   radius_m: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`render`, plus which particle each pixel shows.

    Returns:
        rgb (H, W, 3) uint8, depth (H, W) float32 m (0 = no return), and index (H, W) int64:
        the index (into ``scene.positions(copy)``) of the particle whose splat is nearest the
        camera at that pixel, -1 where the plate or nothing is seen.
    """
    x = scene.positions(copy=copy)
    col = scene.colors()
    if radius_m is None:
        radius_m = 0.75 * (particle_spacing(scene) or 0.0)
    rgb, depth = _plate_background(scene, camera)
    H, W = camera.height, camera.width
    index = np.full((H, W), -1, np.int64)
    u, v, z = camera.project(x)
    ok = z > 1e-6
    pid = np.flatnonzero(ok)
    u, v, z, col = u[ok], v[ok], z[ok], col[ok]
    # draw far to near so that the nearest particle is written last and wins each pixel
    order = np.argsort(-z, kind="stable")
    u, v, z, col, pid = u[order], v[order], z[order], col[order], pid[order]
    r_px = np.maximum(0.5, camera.fx * radius_m / z)
    rmax = int(math.ceil(r_px.max())) if len(r_px) else 0
    zbuf = np.where(depth > 0, depth, np.inf).astype(np.float64)
    for dv in range(-rmax, rmax + 1):
        for du in range(-rmax, rmax + 1):
            sel = du * du + dv * dv <= r_px**2
            pu = np.round(u[sel] + du).astype(np.int64)
            pv = np.round(v[sel] + dv).astype(np.int64)
            inb = (pu >= 0) & (pu < W) & (pv >= 0) & (pv < H)
            pu, pv, zz, cc, ii = pu[inb], pv[inb], z[sel][inb], col[sel][inb], pid[sel][inb]
            near = zz < zbuf[pv, pu]
            pu, pv, zz, cc, ii = pu[near], pv[near], zz[near], cc[near], ii[near]
            zbuf[pv, pu] = zz  # repeated pixels: the last (nearest, by the sort) wins
            rgb[pv, pu] = cc
            index[pv, pu] = ii
    depth = np.where(np.isfinite(zbuf), zbuf, 0.0).astype(np.float32)
    return (np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8), depth, index
