"""Record the demonstrations, one per task, into data/demos/<task>/: the thesis's five and the
three two-object tasks of thesis 5.1 (lego_tray, ball_tray, lego_jenga).

Each demonstration was made at the recorder panel (litebot.widgets.recorder_panel) by looking
at the wrist and over-the-shoulder pictures; RECIPES below are the presses that made them, so
this script records them again, e.g. with the other renderer:

    python data/record_demos.py                                  # egl, 512x512, data/demos
    python data/record_demos.py --renderer tiny --out data/demos_tiny
    python data/record_demos.py --only mug --pictures /tmp/mug   # wrist/shoulder after each keyframe

A recipe starts with the start pose the context is captured from ("start x y height yaw": the
hand looking straight down, the wrist camera's axis through table point (x, y), the end
effector at ``height`` metres, turned ``yaw`` degrees). The scenes are data/suites/demos.json.
Nothing here reads an object's pose.

A two-object recipe has two stages (thesis 5.1): the first picks its object and lifts it; then
the hand moves, the object held, to where the wrist camera looks straight down at the second
object, and "cut" captures the second stage's context there; the second stage lowers the held
object onto or into the second, opens the gripper and lifts away. After recording, each
demonstration is replayed in a fresh copy of its scene and its task's check
(litebot.sim.tasks.check) is run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from litebot.demo import load, save  # noqa: E402
from litebot.record import Recorder, perform, replay  # noqa: E402
from litebot.scenes import load_suite, task_objects  # noqa: E402

IMAGE_SIZE = 512  # our default context size (the thesis used 1024): 4x fewer pixels to match
RENDERER = "egl"

# The first stage of a two-object recipe: the pick of the lego recipe, or of the ball recipe
# lifted to 0.59 m as well, from a start pose above the object.
LEGO_PICK = ["context", "step 0.02", "+x*3", "-z*2", "keyframe", "step 0.04", "-z*3", "keyframe",
             "gripper", "keyframe", "step 0.05", "+z*3", "keyframe"]
BALL_PICK = ["context", "step 0.02", "+x*3", "-z*2", "keyframe", "step 0.035", "-z*3", "keyframe",
             "gripper", "keyframe", "step 0.045", "+z*3", "keyframe"]


def _two_stage(pick, view, lower):
    """A two-object recipe (thesis 5.1): the first stage's ``pick`` (the object lifted to 0.59
    m), the jogs to where the wrist camera looks straight down at the second object (``view``;
    the object held shows at the image's bottom edge, 2.5 % of the frame for the lego and 7 %
    for the ball), "cut" there for the second stage's context, then the hand 6 cm on over the
    second object's centre, ``lower`` until the held object's bottom is ~1 cm above the tray's
    floor or the block's top, let go and lift 15 cm away. The poses were read once from the
    scene with a scratch script, as the depth image gave the other recipes'."""
    return (pick + view + ["cut", "step 0.02", "+x*3", "keyframe"] + lower
            + ["keyframe", "gripper", "keyframe", "step 0.05", "+z*3", "keyframe"])


RECIPES = {
    # a small brick, wholly in view: from above, fingers across its x faces; lift 15 cm
    "lego": {
        "start": (0.6, 0.0, 0.6, 0.0),
        "notes": "Lego brick wholly in view; grasped from above across its x faces, lifted 15 cm.",
        "presses": ["context", "step 0.02", "+x*3", "-z*2", "keyframe",
                    "step 0.04", "-z*3", "keyframe", "gripper", "keyframe",
                    "step 0.05", "+z*3", "keyframe"],
    },
    # the mug's -y side is out of frame (the thesis left part of the mug out, Appendix B); the
    # handle's outer bar, read off the depth at y = 0.025 m, z = 0.48 m, is pinched along x
    "mug": {
        "start": (0.5, 0.02, 0.62, 0.0),
        "notes": "Mug with its far side out of frame; picked by the outer bar of its handle with "
                 "the hand turned 90 deg, lifted 15 cm.",
        "presses": ["context", "turn 15", "+yaw*6", "step 0.02", "+x*3", "step 0.005", "+y",
                    "step 0.01", "-z*4", "keyframe", "step 0.05", "-z*2", "keyframe",
                    "gripper", "keyframe", "+z*3", "keyframe"],
    },
    # a 6 cm ball, wholly in view: fingers across its centre, 0.455 m up; lift 15 cm
    "ball": {
        "start": (0.6, 0.0, 0.6, 0.0),
        "notes": "Ball wholly in view; grasped across its centre, lifted 15 cm.",
        "presses": ["context", "step 0.02", "+x*3", "-z*2", "keyframe",
                    "step 0.035", "-z*3", "keyframe", "gripper", "keyframe",
                    "step 0.05", "+z*3", "keyframe"],
    },
    # the block's +y end is out of frame (as in the thesis, Appendix B); the hand turns 90 deg
    # so the fingers close across the block's 5 cm width
    "jenga": {
        "start": (0.41, -0.17, 0.55, 0.0),
        "notes": "Jenga block with one end out of frame; grasped across its width at its middle "
                 "with the hand turned 90 deg, lifted 15 cm.",
        "presses": ["context", "step 0.02", "+x*3", "step 0.01", "+y*7", "turn 15", "+yaw*6",
                    "+z", "keyframe", "step 0.04", "-z*3", "keyframe", "gripper", "keyframe",
                    "step 0.05", "+z*3", "keyframe"],
    },
    # only the first two dominoes are in view (the thesis left most of the line out); the
    # closed hand comes down 5 cm behind the first domino and pushes 8 cm along the line
    "domino": {
        "start": (0.45, 0.0, 0.55, 0.0),
        "notes": "Domino line with all but its first two dominoes out of frame; the closed hand "
                 "pushes the first domino over along the line, 3.4 cm above the table.",
        "presses": ["context", "gripper", "turn 15", "+yaw*6", "step 0.02", "+x*3", "keyframe",
                    "step 0.03", "-z*3", "keyframe", "step 0.02", "+x*4", "keyframe"],
    },
    # Two objects, two stages (thesis 5.1): _two_stage below.
    "lego_tray": {
        "start": (0.45, -0.22, 0.6, 0.0),
        "notes": "Lego brick into the tray, two stages: grasped from above across its x faces and "
                 "lifted 15 cm; the second stage's context looks straight down at the tray from "
                 "0.59 m with the brick held; lowered to 1 cm above the tray's floor, let go, "
                 "the hand lifted 15 cm.",
        "presses": _two_stage(LEGO_PICK, ["step 0.02", "-x*3", "step 0.04", "+y*6"],
                              ["step 0.05", "-z*2", "step 0.01", "-z*3"]),
    },
    "ball_tray": {
        "start": (0.45, 0.22, 0.6, 0.0),
        "notes": "Ball into the tray, two stages: grasped across its centre and lifted 13.5 cm; "
                 "the second stage's context looks straight down at the tray from 0.59 m with "
                 "the ball held; lowered to 1 cm above the tray's floor, let go, the hand "
                 "lifted 15 cm.",
        "presses": _two_stage(BALL_PICK, ["step 0.02", "-x*3", "step 0.04", "-y*6"],
                              ["step 0.04", "-z*3"]),
    },
    # the block lies along y (yaw 90 deg): the brick slides along it in the fingers, not across
    "lego_jenga": {
        "start": (0.42, 0.22, 0.6, 0.0),
        "notes": "Lego brick onto the jenga block, two stages: grasped from above across its x "
                 "faces and lifted 15 cm; the second stage's context looks straight down at the "
                 "block from 0.59 m with the brick held; lowered to 1 cm above the block's top, "
                 "let go, the hand lifted 15 cm.",
        "presses": _two_stage(LEGO_PICK, ["step 0.02", "-x*2", "step 0.04", "-y*6"],
                              ["step 0.05", "-z*2", "step 0.01", "-z"]),
    },
}


def record(task: str, trial, renderer: str, image_size: int, pictures: Path | None = None,
           table: str = "wood", camera_up_m: float = 0.0):
    """Record one recipe in a fresh demo scene, the wrist camera ``camera_up_m`` further up the
    wrist (the same end-effector poses: a camera moved along the hand's axis looks straight down
    from above the same point); return the Demonstration."""
    from litebot.sim import World, start_pose

    recipe = RECIPES[task]
    with World.from_trial(trial, image_size=image_size, renderer=renderer, table=table,
                          camera_up_m=camera_up_m) as world:
        recorder = Recorder(world)
        x, y, height, yaw_deg = recipe["start"]
        if not recorder.go_to(start_pose((x, y), height, np.radians(yaw_deg), camera_up_m)):
            raise SystemExit(f"{task}: start pose out of reach: {recorder.message}")
        for line in recipe["presses"]:
            perform(recorder, line)
            if pictures is not None and line in ("context", "keyframe", "cut"):
                _pictures(world, pictures, f"{task}_{len(recorder.keyframes):02d}_{line}")
        notes = (f"{recipe['notes']} Start pose: wrist camera axis through table point ({x}, {y}) m, "
                 f"end effector at z = {height} m, yaw {yaw_deg} deg. Recorded by data/record_demos.py "
                 f"in scene {trial.id!r} of data/suites/demos.json.")
        extra = {"trial": trial.to_json(), "recipe": recipe["presses"], "start": list(recipe["start"]),
                 "table": table, "camera_up_m": camera_up_m}
        return recorder.finish(task, task, notes=notes, extra=extra)


def _pictures(world, folder: Path, stem: str) -> None:
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    Image.fromarray(world.capture().rgb).save(folder / f"{stem}_wrist.png")
    Image.fromarray(world.shoulder_view()).save(folder / f"{stem}_shoulder.png")


def check_replay(demo, trial, renderer: str, table: str = "wood") -> str:
    """Replay the saved demonstration in a fresh copy of its scene and run the task's check."""
    from litebot.sim import World
    from litebot.sim.tasks import check, rest_height

    with World.from_trial(trial, image_size=64, renderer=renderer, table=table) as world:
        rest_height(world, task_objects(demo.task)[0])  # a pick check measures the lift from here
        replay(demo, world)
        outcome = check(world, demo.task)
    return f"{'OK  ' if outcome else 'FAIL'} {outcome.message}"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--renderer", default=RENDERER, choices=("egl", "tiny"))
    parser.add_argument("--size", type=int, default=IMAGE_SIZE, help="context image size, pixels")
    parser.add_argument("--out", type=Path, default=HERE / "demos")
    parser.add_argument("--suite", type=Path, default=HERE / "suites" / "demos.json")
    parser.add_argument("--only", nargs="*", default=None, help="tasks to record (default: all)")
    parser.add_argument("--pictures", type=Path, default=None,
                        help="save wrist and shoulder pictures at each keyframe here")
    parser.add_argument("--no-check", action="store_true", help="skip the replay check")
    parser.add_argument("--camera-up", type=float, default=0.0, metavar="M",
                        help="mount the wrist camera M metres further up the wrist (thesis 5.1)")
    parser.add_argument("--table", default="wood", choices=("wood", "grey"),
                        help="the table's look: wood texture (default) or flat grey as in the thesis")
    args = parser.parse_args(argv)
    suite = load_suite(args.suite)
    failed = 0
    for task in args.only or list(RECIPES):
        t0 = time.perf_counter()
        trial = suite[f"{task}-demo"]
        demo = record(task, trial, args.renderer, args.size, args.pictures, args.table,
                      args.camera_up)
        folder = save(demo, args.out / task)
        line = f"{task:10s} K={len(demo)} S={len(demo.stages)} {demo.meta.renderer} {demo.meta.image_size[0]}x{demo.meta.image_size[1]}"
        if not args.no_check:
            verdict = check_replay(load(folder), trial, args.renderer, args.table)
            failed += verdict.startswith("FAIL")
            line += f"  replay: {verdict}"
        print(f"{line}  ({time.perf_counter() - t0:.1f} s) -> {folder}", flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
