"""How long a wrist frame takes with each renderer, and how far the renderers agree.

For EGL and TinyRenderer at 512 and 1024 pixels, in the default scene (``DEFAULT_TRIAL``) seen
from a start pose looking down at the mug and the lego brick (thesis 3.2.4), this prints the
median time of ``World.capture`` over ``--frames`` frames after a separate first (warm-up) frame,
then the depth and segmentation agreement of the two renderers from that same pose.

    .venv/bin/python benchmarks/render.py [--frames 10] [--sizes 512 1024] [--agreement-size 512]
"""

import argparse
import contextlib
import ctypes
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from litebot.scenes import DEFAULT_TRIAL  # noqa: E402
from litebot.sim.world import World, _quiet_stdout, start_pose  # noqa: E402
from litebot.viz.camera import compare_renderers  # noqa: E402

RENDERERS = ("egl", "tiny")
# Camera axis through a point between the mug (0.5, 0) and the brick (0.62, 0.1); the camera is
# then 0.30 m above the table top and both objects are in view.
LOOK_AT_XY = (0.56, 0.05)
EE_HEIGHT = 0.65


@contextlib.contextmanager
def quiet_c_stdout():
    """Keep what PyBullet's and Mesa's C code print (vendor line, "Destroy EGL OpenGL window")
    out of the table: C's stdout buffer is flushed while the descriptor still points at null."""
    with _quiet_stdout():
        try:
            yield
        finally:
            ctypes.CDLL(None).fflush(None)


def time_frames(world, frames):
    """Capture ``1 + frames`` times; return (first frame seconds, per-frame seconds, last obs)."""
    wall = time.perf_counter()
    with quiet_c_stdout():  # Mesa prints its vendor line on the first EGL frame
        first = world.capture()
    first_s = time.perf_counter() - wall
    seconds, obs = [], first
    for _ in range(frames):
        wall = time.perf_counter()
        obs = world.capture()
        seconds.append(time.perf_counter() - wall)
    return first_s, seconds, obs


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=10, help="timed frames after the warm-up")
    parser.add_argument("--sizes", type=int, nargs="+", default=[512, 1024])
    parser.add_argument("--agreement-size", type=int, default=512)
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error("--frames must be at least 1")

    X_WE = start_pose(LOOK_AT_XY, height=EE_HEIGHT)
    rows, last = [], {}
    for size in sorted(set(args.sizes) | {args.agreement_size}):
        for renderer in RENDERERS:
            world = World.from_trial(DEFAULT_TRIAL, renderer=renderer, image_size=size)
            try:
                world.move_to(X_WE, teleport=True)
                first_s, seconds, obs = time_frames(world, args.frames)
                scenery = (world.plane, world.table, world.robot.body)
            finally:
                with quiet_c_stdout():
                    world.close()
            if size in args.sizes:
                rows.append((renderer, size, first_s, statistics.median(seconds),
                             min(seconds), max(seconds)))
            if size == args.agreement_size:
                last[renderer] = obs

    print(f"# Wrist-camera render time ({args.frames} frames after one warm-up frame)\n")
    print("| renderer | size | first frame (s) | median (s) | min (s) | max (s) | median fps |")
    print("|---|---|---|---|---|---|---|")
    for renderer, size, first_s, med, lo, hi in rows:
        print(f"| {renderer} | {size}x{size} | {first_s:.3f} | {med:.3f} | {lo:.3f} | {hi:.3f} "
              f"| {1.0 / med:.1f} |")
    print(f"\nMeasured: wall-clock time of World.capture() (getCameraImage plus conversion of the "
          f"depth buffer to metres), one fresh World per renderer and size, pose "
          f"start_pose({LOOK_AT_XY}, height={EE_HEIGHT}) reached by teleport; the first frame "
          f"is timed apart and left out of the median. {platform.platform()}, "
          f"Python {platform.python_version()}.")

    agree = compare_renderers(last["egl"], last["tiny"], scenery_ids=scenery)
    n = args.agreement_size
    print(f"\n# EGL against TinyRenderer at {n}x{n}, same pose\n")
    print("| measure | value |")
    print("|---|---|")
    print(f"| depth, all valid pixels: max / median abs diff | {agree.depth_max_mm:.2f} / "
          f"{agree.depth_median_mm:.3f} mm |")
    print(f"| depth, object pixels: median / 95th pct abs diff | {agree.object_median_mm:.3f} / "
          f"{agree.object_p95_mm:.3f} mm |")
    print(f"| depth, table away from edges: max abs diff | {agree.flat_max_mm:.3f} mm |")
    print(f"| segmentation: equal pixels | {100 * agree.segmentation_equal:.2f} % |")
    print(f"| colour: mean abs diff | {agree.rgb_mean_abs:.1f} / 255 |")
    print("\nLarge depth differences sit on silhouettes and steep surfaces (the mug's inner "
          "wall), where a sub-pixel offset between the renderers' sampling moves the edge.")


if __name__ == "__main__":
    main()
