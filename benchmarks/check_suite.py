"""Check a suite's trials before anyone evaluates on them: is each object on the table, in the
wrist camera's view from its demonstration's start pose, and can the task be done there?

For every trial, :func:`litebot.sim.feasibility.check_trial` builds the scene, moves the arm to the
start pose of the task's demonstration (its context pose ``X_WE``, where LiteBot takes its live
capture), captures, and counts the pixels of the task object in the simulator's segmentation.
With ``--scripted`` the scene is then solved from ground truth
(``litebot.sim.tasks.scripted_solution``), which checks that the grasp is within the arm's reach.
Distractors are checked to stand at least 8 cm (centre to centre) from the object. The scene
generator (``litebot suite``) runs the same check on every trial it draws.

    python benchmarks/check_suite.py data/suites/thesis.json --scripted
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from litebot.demo import load_corpus  # noqa: E402
from litebot.scenes import load_suite  # noqa: E402
from litebot.sim.feasibility import check_trial, stage_poses  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("suite", nargs="+", help="suite JSON files")
    parser.add_argument("--demos", default=str(ROOT / "data" / "demos"))
    parser.add_argument("--size", type=int, default=512, help="wrist image size (the demos' is 512)")
    parser.add_argument("--renderer", default="egl", choices=["auto", "egl", "tiny"])
    parser.add_argument("--scripted", action="store_true", help="also solve each trial from ground truth")
    args = parser.parse_args(argv)
    poses = stage_poses(load_corpus(args.demos))  # a two-object task: each stage's object in view
    bad = 0
    for path in args.suite:
        suite = load_suite(path)
        print(f"{path}: {len(suite)} trials")
        print(f"  {'trial':<22} {'on table':>8} {'pixels':>7} {'cut off':>7} {'distractor':>12} {'scripted':>8}")
        t0 = time.perf_counter()
        for trial in suite:
            r = check_trial(trial, poses, args.size, args.renderer, args.scripted)
            bad += not r.ok
            dist = ",".join(f"{d:.3f}" for d in r.distractor_m) or "-"
            scripted = "-" if r.scripted is None else str(r.scripted)
            pixels = "+".join(str(n) for n in r.stage_pixels)
            print(f"  {r.id:<22} {str(r.on_table):>8} {pixels:>7} {str(r.cut_off):>7} "
                  f"{dist:>12} {scripted:>8} {'' if r.ok else 'CHECK: ' + r.message}")
        print(f"  checked in {time.perf_counter() - t0:.1f} s")
    print(f"{bad} trial(s) need a look" if bad else "all trials pass")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
