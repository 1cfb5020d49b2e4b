"""How long a wrist frame takes with each renderer, and how far the renderers agree.

For EGL and TinyRenderer at 512 and 1024 pixels, in the default scene (``DEFAULT_TRIAL``) seen
from a start pose looking down at the mug and the lego brick (thesis 3.2.4), this prints the
median time of ``World.capture`` over ``--frames`` frames after a separate first frame, for each
way of drawing the arm (``arm_visuals``: the whole arm, or without the links the wrist camera
never sees) and, with EGL, with its shadow pass on or really off (``shadow_pass``; issue 13).
Each variant's world is built once a round, ``--rounds`` rounds, so that a machine whose speed
drifts falls on all variants alike; the median is over every round's frames. The machine's
speed probe (``litebot.evaluate.speed_probe_ms``) is printed before and after. Then the depth
and segmentation agreement of the two renderers, World's defaults, from that same pose.

    .venv/bin/python benchmarks/render.py [--frames 10] [--rounds 3] [--sizes 512 1024]
                                          [--agreement-size 512]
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

from litebot.evaluate import speed_probe_ms  # noqa: E402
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
    """Capture ``1 + frames`` times; return (first frame s, per-frame capture s, per-frame
    getCameraImage s, last obs)."""
    wall = time.perf_counter()
    with quiet_c_stdout():  # Mesa prints its vendor line on the first EGL frame
        first = world.capture()
    first_s = time.perf_counter() - wall
    seconds, render, obs = [], [], first
    for _ in range(frames):
        wall = time.perf_counter()
        obs = world.capture()
        seconds.append(time.perf_counter() - wall)
        render.append(obs.meta["render_seconds"])
    return first_s, seconds, render, obs


#: (renderer, arm_visuals, shadow_pass): the first is how every wrist frame was drawn before
#: issue 13 (EGL's shadow pass cannot be turned off through PyBullet's API)
VARIANTS = (("egl", True, True), ("egl", True, False), ("egl", False, True), ("egl", False, False),
            ("tiny", True, False), ("tiny", False, False))
#: World's defaults, whose EGL and TinyRenderer frames the agreement table compares
DEFAULTS = (("egl", True, False), ("tiny", True, False))


def measure(size, variant, frames, X_WE):
    renderer, arm_visuals, shadow_pass = variant
    world = World.from_trial(DEFAULT_TRIAL, renderer=renderer, image_size=size,
                             arm_visuals=arm_visuals, shadow_pass=shadow_pass)
    try:
        world.move_to(X_WE, teleport=True)
        first_s, seconds, render, obs = time_frames(world, frames)
        scenery = (world.plane, world.table, world.robot.body)
    finally:
        with quiet_c_stdout():
            world.close()
    return first_s, seconds, render, obs, scenery


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=10, help="timed frames a round, after the first")
    parser.add_argument("--rounds", type=int, default=3, help="worlds built per variant, interleaved")
    parser.add_argument("--sizes", type=int, nargs="+", default=[512, 1024])
    parser.add_argument("--agreement-size", type=int, default=512)
    args = parser.parse_args(argv)
    if args.frames < 1 or args.rounds < 1:
        parser.error("--frames and --rounds must be at least 1")

    X_WE = start_pose(LOOK_AT_XY, height=EE_HEIGHT)
    probe = [speed_probe_ms()]
    timed, last = {}, {}
    for size in sorted(set(args.sizes) | {args.agreement_size}):
        variants = VARIANTS if size in args.sizes else DEFAULTS
        for _ in range(args.rounds if size in args.sizes else 1):
            for variant in variants:
                first_s, seconds, render, obs, scenery = measure(size, variant, args.frames, X_WE)
                row = timed.setdefault((size, variant), ([], [], []))
                row[0].append(first_s)
                row[1].extend(seconds)
                row[2].extend(render)
                if size == args.agreement_size and variant in DEFAULTS:
                    last[variant[0]] = obs
    probe.append(speed_probe_ms())

    print(f"# Wrist-camera render time ({args.rounds} rounds of {args.frames} frames, each after "
          f"a first frame)\n")
    print("| renderer | size | arm | shadow pass | first frame (s) | median capture (s) | "
          "median getCameraImage (s) | min (s) | max (s) | median fps |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for (size, (renderer, arm, shadow)), (first, seconds, render) in timed.items():
        if size not in args.sizes:
            continue
        med = statistics.median(seconds)
        print(f"| {renderer} | {size}x{size} | {'whole' if arm else 'wrist (no links 3-7)'} | "
              f"{('on' if shadow else 'off') if renderer == 'egl' else '-'} | "
              f"{statistics.median(first):.3f} | {med:.4f} | {statistics.median(render):.4f} | "
              f"{min(seconds):.3f} | {max(seconds):.3f} | {1.0 / med:.1f} |")
    print(f"\nMeasured: wall-clock time of World.capture() (getCameraImage plus conversion of the "
          f"depth buffer to metres) and of its getCameraImage call alone, a fresh World per "
          f"variant, size and round, pose start_pose({LOOK_AT_XY}, height={EE_HEIGHT}) reached "
          f"by teleport; the first frame is timed apart and left out of the medians. Speed probe "
          f"{probe[0]:.0f} ms before, {probe[1]:.0f} ms after (114 ms on the day issue 4 set "
          f"the speed targets). {platform.platform()}, Python {platform.python_version()}.")

    agree = compare_renderers(last["egl"], last["tiny"], scenery_ids=scenery)
    n = args.agreement_size
    print(f"\n# EGL against TinyRenderer at {n}x{n}, same pose, World's defaults (whole arm, "
          f"EGL's shadow pass off)\n")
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
