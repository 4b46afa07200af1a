"""perception: RGB-D plate observation -> food items, meshes and particles (Real2Sim), and back
to images (Sim2Real); SPANet-soft success prediction in :mod:`perception.spanet_soft`.

    import perception
    obs, truth = perception.synthetic.load_plate("plate_07")
    instances = perception.segment(obs)                 # [Instance(mask, label, confidence)]
    content = perception.real2sim(obs, instances)       # FoodItems + particles per item
    content.add_to(scene)                               # into an mpm.Scene
    image = perception.sim2real(scene, camera)          # Observation rendered from particles

Frames: an Observation's camera_pose is T_plate_camera; every result is in the plate frame.
Nothing heavy is imported here: torch (spanet_soft), mpm/Taichi and trimesh load on first use.
"""
from __future__ import annotations

import importlib
from typing import Any

from . import classifiers, footprint, palette, synthetic
from .errors import (
    AdapterError,
    AdapterUnavailableError,
    CameraFileError,
    DepthUnitError,
    InstanceError,
    ObservationError,
    PerceptionError,
    PlateNotFoundError,
    Real2SimError,
    SyntheticPlateError,
)
from .observation import (
    D435_K,
    CameraFile,
    Observation,
    PoseSource,
    depth_from_millimetres,
    intrinsics_matrix,
    load_camera_file,
    load_depth,
    load_intrinsics,
    load_observation,
    load_rgb,
    look_at_pose,
    save_depth_png,
)

# The functions take the names of their modules (the contract: perception.real2sim(...),
# perception.segment(...)); reach module contents with `from perception.real2sim import ...`.
from .plate_frame import PlateFrame, estimate_plate_frame
from .real2sim import ItemContent, QualityFlags, Real2SimConfig, SceneContent, real2sim
from .segment import Instance, PlateEstimate, SegmentConfig, detect_plate, segment
from .sim2real import SceneState, sim2real, sim2real_camera

_LAZY = {
    "spanet_soft": ("perception.spanet_soft", None),
    "adapters": ("perception.adapters", None),
}


def __getattr__(name: str) -> Any:
    # real2sim/sim2real pull in trimesh and mpm (Taichi); spanet_soft pulls in torch: load on use.
    if name in _LAZY:
        mod, attr = _LAZY[name]
        m = importlib.import_module(mod)
        return m if attr is None else getattr(m, attr)
    raise AttributeError(f"module 'perception' has no attribute {name!r}")


__all__ = [
    "AdapterError", "AdapterUnavailableError", "CameraFile", "CameraFileError", "load_camera_file",
    "D435_K", "DepthUnitError", "Instance", "InstanceError", "ItemContent",
    "Observation", "ObservationError", "PerceptionError", "PlateEstimate", "PlateNotFoundError",
    "QualityFlags", "Real2SimConfig", "Real2SimError", "SceneContent", "SceneState", "sim2real_camera", "SegmentConfig", "SyntheticPlateError", "classifiers",
    "PlateFrame", "PoseSource", "estimate_plate_frame",
    "depth_from_millimetres", "detect_plate", "footprint", "intrinsics_matrix", "load_depth",
    "load_intrinsics", "load_observation", "load_rgb", "look_at_pose", "palette", "real2sim",
    "save_depth_png", "segment", "sim2real", "spanet_soft", "synthetic",
]
