"""``repeat-feeding demo`` and ``repeat-feeding plan``: the REPeat loop on a plate."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..cli import UsageError, check_robot
from ..decision import PRE_ACQUISITION_ACTIONS
from ..quality import Quality
from . import _record_args as record_args


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default="kinova_gen3_7dof", help="embodiment (default kinova_gen3_7dof)")
    p.add_argument("--out", default="out", help="output folder (default ./out)")
    p.add_argument("--quality", choices=[q.value for q in Quality], default=Quality.FAST.value,
                   help="simulation resolution (default fast)")
    p.add_argument("--arch", choices=("auto", "cpu", "gpu"), default="auto", help="simulator architecture (default auto)")
    p.add_argument("--threshold", type=float, default=0.7, help="direct acquisition at or above this success (0.7)")
    p.add_argument("--candidates", default=",".join(PRE_ACQUISITION_ACTIONS),
                   help="comma-separated pre-acquisition candidates to simulate (default: all six)")
    p.add_argument("--checkpoint", help="SPANet-soft checkpoint (default: the feature prior)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.add_argument("--execute", action="store_true",
                   help="then execute the plan in the simulated plate (MPM carries it from action to action): "
                        "pre-acquisition, re-observe, repeat once if not improved, acquisition planned for the "
                        "item as re-observed; writes execution.json")
    record_args.add(p, "the run: the observation, segmentation and items, every simulated candidate's "
                       "particles, fork, force and outcome, and the chosen plan")


def register(sub: argparse._SubParsersAction) -> None:
    d = sub.add_parser("demo", help="the REPeat loop on a bundled synthetic plate (no setup, no weights)",
                       description="Run REPeat on one of the fifteen synthetic plates: predict, simulate the "
                                   "pre-acquisition candidates where needed, choose, validate; writes plan.json, "
                                   "plan.png, candidates_item<k>.png and summary.txt into --out.")
    d.add_argument("--plate", default="plate_09",
                   help="plate_01 ... plate_15 (default plate_09: a push carries its isolated rice mound against a wall)")
    _common(d)
    d.set_defaults(func=run_demo)
    p = sub.add_parser("plan", help="the REPeat loop on your own RGB-D observation",
                       description="Run REPeat on an RGB image, a depth image (16-bit PNG in mm or .npy in m) "
                                   "and a camera file (JSON/TOML with fx, fy, cx, cy[, width, height] or K, and "
                                   "optionally camera_pose: the 4x4 camera-to-plate transform, m; without it the "
                                   "plate frame is estimated from the depth, and plan.json's \"camera\" says so).")
    p.add_argument("--rgb", required=True, help="colour image (PNG/JPEG, RGB)")
    p.add_argument("--depth", required=True, help="depth aligned to the colour image: 16-bit PNG in mm or .npy in m")
    p.add_argument("--camera", required=True, help="camera file: intrinsics, optionally camera_pose")
    p.add_argument("--joints", metavar="Q1,Q2,...",
                   help="the arm's joint angles when the frame was taken, rad, comma-separated (the --robot's arm "
                        "joints, optionally then the utensil's pitch and roll): the camera pose comes from the "
                        "arm through the robot config's camera mount and plate placement, the utensil is masked "
                        "out of the image, and the plate seen in the depth is checked against the config's "
                        "(plan.json's \"camera\")")
    _common(p)
    p.set_defaults(func=run_plan)


def _config(args):
    from ..pipeline import LoopConfig

    cands = tuple(c for c in args.candidates.split(",") if c)
    return LoopConfig(robot=args.robot, threshold=args.threshold, quality=args.quality, arch=args.arch,
                      checkpoint=args.checkpoint, candidates=cands)


def _run(obs, args, camera_note: dict | None = None) -> int:

    from ..pipeline import run_plate
    from ..report import summary_text, write_outputs

    check_robot(args.robot)
    cfg = _config(args)
    if cfg.arch == "gpu":
        import mpm

        # before segmentation and reconstruction, not after them
        if not mpm.runtime.cuda_available():
            raise UsageError("--arch gpu: no usable CUDA GPU on this machine (use --arch auto or --arch cpu)")
    say = (lambda m: None) if args.quiet else (lambda m: print(f"[repeat] {m}", file=sys.stderr, flush=True))
    if obs.plate_frame is not None:
        est = obs.plate_frame
        say(f"no camera_pose given: plate frame estimated from the depth ({est.method.value}, outline radius "
            f"{est.radius_m * 1000:.0f} mm, confidence {est.confidence:.2f})")
    recorder = record_args.open_recorder(args)
    try:
        result = run_plate(obs, cfg, progress=say, recorder=recorder)
        if recorder is not None:
            from ..report import record_result

            record_result(recorder, result)
    finally:
        if recorder is not None:
            recorder.close()
    if camera_note:
        result.camera.update(camera_note)
    files = write_outputs(Path(args.out), obs, result)
    if recorder is not None:
        files.append(recorder.options.path)
    print(summary_text(result), end="")
    if args.execute and result.items:
        files.append(_execute(obs, result, Path(args.out), say))
    print("wrote " + ", ".join(str(f) for f in files))
    if not result.items:
        print("no food found on the plate: the plan is empty")
    return 0


def _execute(obs, result, out: Path, say) -> Path:
    from skills.files import write_atomic

    from ..execute import SimWorld, execute_plate

    say("executing the plan in the simulated plate")
    runs = execute_plate(result, SimWorld(obs, result))
    for ex in runs:
        seen = ", ".join(f"{s:.2f}" for s in ex.reobserved)
        print(f"executed item {ex.item_id} ({ex.food_class}): {' -> '.join(ex.executed) or 'nothing'}"
              + (f"; re-observed best success {seen}" if seen else "")
              + "".join(f"; {n}" for n in ex.notes))
    path = out / "execution.json"
    write_atomic(path, json.dumps({"schema_version": 1, "type": "REPeatExecution", "world": "mpm simulation",
                                   "items": [ex.to_dict() for ex in runs]}, indent=1))
    return path


def run_demo(args) -> int:
    import perception
    from perception.errors import SyntheticPlateError

    try:
        obs, _ = perception.synthetic.load_plate(args.plate)
    except (SyntheticPlateError, ValueError, IndexError) as e:
        raise UsageError(f"--plate {args.plate!r}: {e}; allowed: plate_01 ... plate_15") from None
    return _run(obs, args)


def run_plan(args) -> int:
    import perception

    for name in ("rgb", "depth", "camera"):
        if not Path(getattr(args, name)).is_file():
            raise UsageError(f"--{name} {getattr(args, name)}: no such file")
    if args.joints is not None:
        return _plan_from_arm(args)
    try:
        # No pose passed: the camera file's camera_pose is taken, else the plate frame is
        # estimated from the depth (a frame with no plate in it is a usage error).
        obs = perception.load_observation(args.rgb, args.depth, args.camera)
    except perception.CameraFileError as e:
        raise UsageError(f"--camera {e}") from None
    except perception.PerceptionError as e:
        raise UsageError(str(e)) from None
    return _run(obs, args)


def _plan_from_arm(args) -> int:
    """``plan --joints``: the camera pose from the arm's kinematics."""
    import numpy as np

    import perception
    import robots
    from robots.camera_view import JointVectorError

    from ..arm_camera import depth_check, observation_from_arm

    try:
        q = np.array([float(v) for v in args.joints.split(",")])
    except ValueError:
        raise UsageError(f"--joints {args.joints!r}: comma-separated joint angles in rad, e.g. 0.1,-0.4,...") from None
    check_robot(args.robot)
    robot = robots.load(args.robot)
    try:
        cam = perception.load_camera_file(args.camera)
    except perception.CameraFileError as e:
        raise UsageError(f"--camera {e}") from None
    if cam.camera_pose is not None:
        raise UsageError(f"--joints with --camera {args.camera}, which holds a camera_pose: give the pose one way "
                         "(drop camera_pose from the file, or --joints)")
    try:
        rgb, depth = perception.load_rgb(args.rgb), perception.load_depth(args.depth)
        cam.check_image(rgb)
        obs = observation_from_arm(rgb, depth, cam.K, robot, q)
    except JointVectorError as e:
        raise UsageError(f"--joints: {e}") from None
    except perception.PerceptionError as e:
        raise UsageError(str(e)) from None
    check = depth_check(obs)
    note = {"robot": robot.name, "joints_rad": [round(float(v), 6) for v in q], "camera_mount": robot.config.camera.mount,
            "utensil_masked_px": int(obs.utensil_mask.sum()) if obs.utensil_mask is not None else 0,
            "plate_in_depth": check.to_dict()}
    if not args.quiet:
        print(f"[repeat] camera pose from {robot.name}'s joints ({robot.config.camera.mount} camera); the utensil "
              f"masks {note['utensil_masked_px']} px", file=sys.stderr, flush=True)
    if check.warning:
        print(f"warning: {check.warning}", file=sys.stderr, flush=True)
        note["warning"] = check.warning
    return _run(obs, args, note)
