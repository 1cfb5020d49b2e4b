"""Check a suite's trials before anyone evaluates on them: is each object on the table, in the
wrist camera's view from its demonstration's start pose, and can the task be done there?

For every trial: build the scene, move the arm to the start pose of the task's demonstration (its
context pose ``X_WE``, where LiteBot takes its live capture), capture, and count the pixels of the
task object in the simulator's segmentation. With ``--scripted`` the scene is then solved from
ground truth (``litebot.sim.tasks.scripted_solution``), which checks that the grasp is within the
arm's reach. Distractors are checked to stand at least 8 cm (centre to centre) from the object.

    python benchmarks/check_suite.py data/suites/thesis.json --scripted
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from litebot.demo import load  # noqa: E402
from litebot.scenes import load_suite  # noqa: E402

MIN_PIXELS = 500  # at 512 px: below this the object is a sliver at the image's edge
MIN_DISTRACTOR_M = 0.08


def check_trial(trial, demos, image_size=512, renderer="egl", scripted=False) -> dict:
    """Build one trial and report what a suite needs of it (see the module docstring)."""
    from litebot.sim import UnreachableError, World
    from litebot.sim.tasks import check, scripted_solution

    demo = demos[trial.task]
    row = {"id": trial.id}
    with World.from_trial(trial, image_size=image_size, renderer=renderer) as world:
        row["on_table"] = all(v["on_table"] for v in world.settle_report.values())
        world.move_to(demo.context.X_WE)
        obs = world.capture()
        bodies = world.objects[trial.task].bodies
        visible = np.isin(obs.segmentation, bodies)
        row["pixels"] = int(visible.sum())
        # share of the object's pixels on the image border: > 0 means it is cut off
        border = np.zeros_like(visible)
        border[:2, :] = border[-2:, :] = border[:, :2] = border[:, -2:] = True
        row["cut_off"] = bool((visible & border).any())
        row["distractor_m"] = [round(float(np.hypot(*np.subtract(d.position[:2], trial.target.position[:2]))), 3)
                               for d in trial.distractors]
        if scripted:
            try:
                scripted_solution(world, trial.task)
                row["scripted"] = bool(check(world, trial.task))
            except UnreachableError as e:
                row["scripted"] = False
                row["error"] = str(e)
    row["ok"] = (row["on_table"] and row["pixels"] >= MIN_PIXELS
                 and all(d >= MIN_DISTRACTOR_M for d in row["distractor_m"])
                 and row.get("scripted", True))
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("suite", nargs="+", help="suite JSON files")
    parser.add_argument("--demos", default=str(ROOT / "data" / "demos"))
    parser.add_argument("--size", type=int, default=512, help="wrist image size (the demos' is 512)")
    parser.add_argument("--renderer", default="egl", choices=["auto", "egl", "tiny"])
    parser.add_argument("--scripted", action="store_true", help="also solve each trial from ground truth")
    args = parser.parse_args(argv)
    demos = {}
    bad = 0
    for path in args.suite:
        suite = load_suite(path)
        for task in {t.task for t in suite}:
            demos.setdefault(task, load(Path(args.demos) / task))
        print(f"{path}: {len(suite)} trials")
        print(f"  {'trial':<10} {'on table':>8} {'pixels':>7} {'cut off':>7} {'distractor':>10} {'scripted':>8}")
        t0 = time.perf_counter()
        for trial in suite:
            r = check_trial(trial, demos, args.size, args.renderer, args.scripted)
            bad += not r["ok"]
            dist = ",".join(f"{d:.3f}" for d in r["distractor_m"]) or "-"
            print(f"  {r['id']:<10} {str(r['on_table']):>8} {r['pixels']:>7} {str(r['cut_off']):>7} "
                  f"{dist:>10} {str(r.get('scripted', '-')):>8} {'' if r['ok'] else 'CHECK'} {r.get('error', '')}")
        print(f"  checked in {time.perf_counter() - t0:.1f} s")
    print(f"{bad} trial(s) need a look" if bad else "all trials pass")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
