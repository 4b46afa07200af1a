"""``repeat-feeding robots``: list the embodiments and what their configs say."""
from __future__ import annotations

import argparse
import json
import sys
from typing import TypedDict


class CameraRow(TypedDict):
    name: str
    mount: str
    width: int
    height: int


class RobotRow(TypedDict):
    """One embodiment as ``repeat-feeding robots --json`` prints it."""

    name: str
    arm_joints: list[str]
    dof: int
    flange: str
    model_source: str
    camera: CameraRow
    plate_center_m: list[float]
    description: str
    converted_meshes: int


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robots", help="list the robot embodiments (configs in robots/configs)",
                       description="List every robot config: arm joints, flange, camera, plate placement. A config "
                                   "that does not load is reported on stderr with its file and skipped; the exit "
                                   "code is then 2.")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import robots
    from robots.model import mesh_cache_dir, urdf_mesh_conversions

    rows: list[RobotRow] = []
    loaded, broken = robots.load_available()
    for r in loaded:
        c = r.config
        rows.append({
            "converted_meshes": len(urdf_mesh_conversions(c)),
            "name": r.name,
            "arm_joints": list(r.arm_joints),
            "dof": r.n_arm,
            "flange": c.flange,
            "model_source": c.model_source,
            "camera": {"name": c.camera.name, "mount": c.camera.mount, "width": c.camera.width, "height": c.camera.height},
            "plate_center_m": list(c.plate.center_m),
            "description": c.description,
        })
    report_broken(broken, "robots")
    if args.json:
        print(json.dumps(rows, indent=2))
        return 2 if broken else 0
    print(f"{'robot':20s} {'dof':>3s}  {'flange':22s} {'camera':22s} {'plate centre (m)':22s}")
    for row in rows:
        cam = f"{row['camera']['name']} ({row['camera']['mount']})"
        pc = ", ".join(f"{v:.3f}" for v in row["plate_center_m"])
        print(f"{row['name']:20s} {row['dof']:3d}  {row['flange']:22s} {cam:22s} ({pc})")
    for row in rows:
        if row["converted_meshes"]:
            print(f"{row['name']}: {row['converted_meshes']} collision meshes MuJoCo cannot read (DAE) are converted "
                  f"to STL, kept in {mesh_cache_dir()}")
    return 2 if broken else 0


def report_broken(broken, command: str) -> None:
    """One stderr line per robot config that did not load (``robots.ConfigFailure``)."""
    for b in broken:
        print(f"repeat-feeding {command}: skipped robot {b.name!r}: its config {b.path} does not load: {b.error}",
              file=sys.stderr)
