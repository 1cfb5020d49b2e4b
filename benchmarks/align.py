"""Alignment on the five Table 4.1 live poses: iterations, align time, final offset vs ground truth.

Usage::

    .venv/bin/python benchmarks/align.py [--repeats 3] [--trials lego-1,domino-1] [--size 512]

Each trial runs the whole default pipeline (``LiteBot(corpus, preset("default")).run(world)``:
look, retrieve, move to the start pose, align, transfer, execute) in a fresh simulated world, then
the simulator's task check. What is measured:

* ``align s``: :attr:`litebot.align.AlignResult.align_seconds`, wall time from the first live
  capture to aligned. It includes every capture (a real render), every estimate and every move
  of the arm with physics running; the median over ``--repeats`` runs of each trial is printed,
  and the median over all trials at the end. Timings are noisy on a shared machine.
* ``dt mm``, ``dyaw deg``: the final offset ``X_WE_final X_WE_demo^-1`` against the true motion
  ``X_WO_live X_WO_demo^-1`` of the object (its first body: the first domino of the line). The
  demonstration's object pose is read from a world built from the scene it was recorded in
  (``demo.meta.extra["trial"]``) after settling, the live one from the trial's world before
  the run. ``dt`` is the distance between where the offset and the true motion take the demo
  object's origin (the table-plane error at the object, mm); ``dyaw`` the difference of the two
  turns about the vertical, folded by the object's symmetry (lego and jenga: 180 deg; the ball's
  yaw is meaningless, shown as n/a).

Ground truth is read here only, on the simulator's side: the pipeline never sees it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TRIALS = ("lego-1", "mug-1", "ball-1", "jenga-1", "domino-1")
SYMMETRY_DEG = {"lego": 180.0, "jenga": 180.0, "mug": 360.0, "domino": 360.0, "ball": None}


def _yaw(X) -> float:
    return float(np.degrees(np.arctan2(X[1, 0], X[0, 0])))


def _fold(d: float, period: float) -> float:
    d = (d + period / 2) % period - period / 2
    return abs(d)


def demo_object_pose(demo, name: str, size: int) -> np.ndarray:
    from litebot.scenes import parse_trial
    from litebot.sim import World

    trial = parse_trial(demo.meta.extra["trial"])
    with World.from_trial(trial, image_size=size) as world:
        return world.object_pose(name)


def run_trial(bot, trial, X_WO_demo, size: int) -> dict:
    from litebot.sim import World
    from litebot.sim.tasks import check

    name = trial.task
    with World.from_trial(trial, image_size=size) as world:
        X_WO_live = world.object_pose(name)
        result = bot.run(world)
        outcome = check(world, trial.task)
    row = {"trial": trial.id, "demo": result.demo, "success": bool(outcome.success),
           "status": result.status, "message": outcome.message}
    if result.align is None:
        return {**row, "iterations": 0, "align_s": float("nan"), "dt_mm": float("nan"),
                "dyaw_deg": float("nan"), "converged": False}
    a = result.align
    X_true = X_WO_live @ np.linalg.inv(X_WO_demo)
    p = X_WO_demo[:3, 3]
    dt = float(1000 * np.linalg.norm((a.offset[:3, :3] @ p + a.offset[:3, 3])
                                     - (X_true[:3, :3] @ p + X_true[:3, 3])))
    period = SYMMETRY_DEG[name]
    dyaw = float("nan") if period is None else _fold(_yaw(a.offset) - _yaw(X_true), period)
    return {**row, "iterations": len(a.iterations), "align_s": a.align_seconds, "dt_mm": dt,
            "dyaw_deg": dyaw, "converged": a.converged,
            "decided": [it.decided for it in a.iterations],
            "errors_mm": [round(float(e), 2) for e in a.errors_mm]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--trials", default=",".join(TRIALS))
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args(argv)

    from litebot.bot import LiteBot, preset
    from litebot.demo import load_corpus
    from litebot.scenes import load_suite

    suite = load_suite(ROOT / "data/suites/thesis.json")
    corpus = load_corpus(ROOT / "data/demos")
    bot = LiteBot(corpus, preset("default").replace(image_size=args.size))
    rows, truth = [], {}
    for tid in args.trials.split(","):
        trial = suite[tid]
        if trial.task not in truth:
            truth[trial.task] = demo_object_pose(corpus[trial.task], trial.task, args.size)
        runs = [run_trial(bot, trial, truth[trial.task], args.size) for _ in range(args.repeats)]
        med = runs[0].copy()
        med["align_s"] = float(np.median([r["align_s"] for r in runs]))
        med["success"] = f"{sum(r['success'] for r in runs)}/{len(runs)}"
        med["all"] = runs
        rows.append(med)
        print(f"{tid:9s} demo {med['demo']:7s} it {med['iterations']}  align "
              f"{med['align_s']:.3f} s  dt {med['dt_mm']:5.1f} mm  dyaw {med['dyaw_deg']:5.2f} deg  "
              f"success {med['success']}  errors {med.get('errors_mm')} decided "
              f"{med.get('decided')}", flush=True)
    print(f"median align time over {len(rows)} trials (each the median of {args.repeats} runs): "
          f"{np.median([r['align_s'] for r in rows]):.3f} s (target < 0.3 s; thesis 6.11 s)")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
