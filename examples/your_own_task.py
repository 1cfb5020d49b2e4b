"""Your own object and task from start to finish, in a plain script (notebook 12 does the same
step by step; the README's "Your own task" shows the command).

    python examples/your_own_task.py --out out/own_task               # 2 trials
    python examples/your_own_task.py --out out/own_task --trials 10

Imported, the file only registers its object and task: ``litebot suite/eval --plugin
examples/your_own_task.py`` imports it so, and so does every process those commands start
(``LITEBOT_PLUGINS``). Run, it then

1. records the demonstration with the recorder panel's presses (:data:`RECIPE`, the calls the
   panel's buttons make, ``litebot.record.perform``) and replays it through the task's check;
2. draws a suite of fresh trials around the demonstration's scene with ``litebot suite``, each
   trial passing the feasibility check (in view, solved by the scripted grasp);
3. evaluates LiteBot on it with ``litebot eval`` and prints the results table.

The object is pybullet_data's duck (``duck_vhacd.urdf``, a clutter object to the shipped tasks,
hence its own name ``toy_duck``), at 0.8 of its size so that it fits the Panda's 8 cm grip,
stood upright (its mesh is modelled y-up). The task: lift it 5 cm and hold it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve()
sys.path.insert(0, str(HERE.parents[1]))  # run from a checkout without installing

from litebot.sim.objects import register_object  # noqa: E402
from litebot.sim.tasks import check_pick, pointing_down, register_task  # noqa: E402

NAME = "toy_duck"
LIFT_M = 0.05  # our task: 5 cm up (the shipped picks ask for 10)
GRASP_UP_M = 0.03  # the fingers close 3 cm above the duck's lowest point, across its body
#: The scene the demonstration is recorded in: the duck alone, facing +x, at x = 0.5 m (the
#: arm's look capture, 0.7 m above the demonstrations' start, is out of reach beyond ~0.55 m).
DEMO_SCENE = {"id": f"{NAME}-demo", "task": NAME,
              "objects": [{"name": NAME, "position": [0.5, 0.0, 0.45], "euler": [0.0, 0.0, 0.0]}]}
#: Start pose of the recording: the wrist camera's axis through table point (x, y), the end
#: effector at this height (metres), yaw 0.
START = (0.5, 0.0, 0.6)
#: The presses that record the demonstration, as at the panel (its step slider in 0.5 cm steps):
#: context; 6 cm on along x (the camera sits 6 cm off the hand), 4 cm down, keyframe; 11 cm
#: down, the fingers 2.8 cm above the table, keyframe; close, keyframe; 15 cm up, keyframe.
RECIPE = ["context", "step 0.02", "+x*3", "-z*2", "keyframe", "step 0.055", "-z*2", "keyframe",
          "gripper", "keyframe", "step 0.05", "+z*3", "keyframe"]


def duck_lifted(world):
    """Our task's check: the duck 5 cm above where it rested, between the fingers after 1 s."""
    return check_pick(world, NAME, lift_m=LIFT_M, task=NAME)


def duck_grasp(world):
    """The scripted solution's grasp, from ground truth: the hand pointing down over the duck's
    centre, turned with it (the fingers close across its 5.5 cm width), GRASP_UP_M above its
    lowest point."""
    import pybullet as p

    lo, hi = p.getAABB(world.objects[NAME].body, -1, physicsClientId=world.client)
    X_WO = world.object_pose(NAME)
    yaw = float(np.arctan2(X_WO[1, 0], X_WO[0, 0]))
    return pointing_down([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2] + GRASP_UP_M], yaw)


def register() -> None:
    """Register the duck and its task (what importing this file does)."""
    register_object(NAME, "duck_vhacd.urdf", scale=0.8, mass_kg=0.05,
                    upright_euler=(np.pi / 2, 0.0, 0.0))
    register_task(NAME, duck_lifted, demo_scene=DEMO_SCENE, grasp=duck_grasp)


register()


def record_demo(out_dir, image_size: int = 512, renderer: str = "auto"):
    """Record the demonstration by :data:`RECIPE` in :data:`DEMO_SCENE`, save it under
    ``out_dir / toy_duck`` and replay it through the task's check; returns (folder, outcome)."""
    from litebot.demo import load, save
    from litebot.record import Recorder, perform, replay
    from litebot.scenes import parse_trial
    from litebot.sim import World, start_pose
    from litebot.sim.tasks import check

    trial = parse_trial(DEMO_SCENE)
    with World.from_trial(trial, image_size=image_size, renderer=renderer) as world:
        recorder = Recorder(world)
        if not recorder.go_to(start_pose(START[:2], START[2])):
            raise SystemExit(f"start pose out of reach: {recorder.message}")
        for line in RECIPE:
            perform(recorder, line)
        demo = recorder.finish(NAME, NAME, notes="The toy duck, grasped across its body from "
                               "above, lifted 15 cm (examples/your_own_task.py).",
                               extra={"trial": trial.to_json(), "recipe": RECIPE})
    folder = save(demo, Path(out_dir) / NAME)
    with World.from_trial(trial, image_size=64, renderer=renderer) as world:
        replay(load(folder), world)
        outcome = check(world, NAME)
    return folder, outcome


def main(argv=None) -> int:
    from litebot import cli

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/own_task"))
    parser.add_argument("--trials", type=int, default=2, help="trials in the suite (default 2)")
    parser.add_argument("--seed", type=int, default=7, help="the suite's seed (default 7)")
    parser.add_argument("--distractors", type=float, default=0.0,
                        help="share of trials with shipped objects beside the duck (default 0)")
    parser.add_argument("--size", type=int, default=512, help="image size, pixels (default 512)")
    parser.add_argument("--renderer", default="auto", choices=["auto", "egl", "tiny"])
    args = parser.parse_args(argv)

    demos, suite = args.out / "demos", args.out / "suite.json"
    folder, outcome = record_demo(demos, args.size, args.renderer)
    print(f"1. recorded {folder}; replayed: {'OK' if outcome else 'FAILED'} - {outcome.message}")
    if not outcome:
        return 1
    plugin = ["--plugin", str(HERE)]
    print("2. litebot suite", flush=True)
    code = cli.main(["suite", *plugin, "--seed", str(args.seed), "--trials", str(args.trials),
                     "--tasks", NAME, "--distractors", str(args.distractors), "--demos", str(demos),
                     "--renderer", args.renderer, "--out", str(suite)])
    if code:
        return code
    print("3. litebot eval", flush=True)
    return cli.main(["eval", *plugin, "--suite", str(suite), "--demos", str(demos),
                     "--out", str(args.out / "eval"), "--force"])


if __name__ == "__main__":
    raise SystemExit(main())
