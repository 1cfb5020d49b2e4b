"""The ``litebot`` command line.

``litebot demo`` builds the default scene, moves the arm to the demonstration start pose,
captures the wrist view and writes ``out/wrist_rgb.png`` and ``out/wrist_depth.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def _depth_png(depth: np.ndarray, far: float) -> np.ndarray:
    """Depth in metres as an 8-bit picture: near bright, far dark, background black."""
    from .camera import valid_depth
    valid = valid_depth(depth, far)
    out = np.zeros(depth.shape, dtype=np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        scaled = 1.0 - np.clip((depth - lo) / max(hi - lo, 1e-6), 0.0, 1.0)
        out[valid] = (40 + 215 * scaled[valid]).astype(np.uint8)
    return out


def cmd_demo(args) -> int:
    from PIL import Image

    from .scenes import DEFAULT_TRIAL, trial_from_json
    from .sim import World, start_pose

    trial = trial_from_json(args.trial_json) if args.trial_json else DEFAULT_TRIAL
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with World.from_trial(trial, renderer=args.renderer, image_size=args.size) as world:
        t_scene = time.perf_counter() - t0
        target = trial.target.position
        X_WE = start_pose(target[:2], height=args.height)
        world.move_to(X_WE)
        obs = world.capture()
        Image.fromarray(obs.rgb).save(out / "wrist_rgb.png")
        Image.fromarray(_depth_png(obs.depth, obs.far)).save(out / "wrist_depth.png")
        report = {
            "trial": trial.id,
            "renderer": obs.renderer,
            "image_size": list(obs.size),
            "scene_seconds": round(t_scene, 3),
            "render_seconds": round(obs.meta["render_seconds"], 3),
            "end_effector_position_m": np.round(world.ee_pose()[:3, 3], 4).tolist(),
            "camera_position_m": np.round(obs.X_WC[:3, 3], 4).tolist(),
            "depth_range_m": [round(float(obs.depth.min()), 3),
                              round(float(obs.depth[obs.depth < obs.far * 0.999].max()), 3)],
            "settled": world.settle_report,
        }
    (out / "demo.json").write_text(json.dumps(report, indent=2))
    print(f"litebot demo: scene {trial.id!r} built in {report['scene_seconds']} s; "
          f"renderer {report['renderer']}, {obs.size[0]}x{obs.size[1]} px")
    print(f"  arm at the start pose, end effector at {report['end_effector_position_m']} m")
    print(f"  wrist view rendered in {report['render_seconds']} s; depth "
          f"{report['depth_range_m'][0]}-{report['depth_range_m'][1]} m")
    print(f"  wrote {out / 'wrist_rgb.png'}, {out / 'wrist_depth.png'}, {out / 'demo.json'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="litebot", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="build the default scene and capture the wrist view")
    demo.add_argument("--out", default="out", help="output folder (default: out)")
    demo.add_argument("--renderer", default="auto", choices=["auto", "egl", "tiny"])
    demo.add_argument("--size", type=int, default=1024, help="wrist image size in pixels (default 1024)")
    demo.add_argument("--height", type=float, default=0.65, help="start pose height in metres")
    demo.add_argument("--trial-json", help="a trial as JSON instead of the default scene")
    demo.set_defaults(func=cmd_demo)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, RuntimeError) as e:  # our named errors derive from these
        print(f"litebot: {type(e).__name__}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
