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

Side by side with another commit::

    .venv/bin/python benchmarks/align.py --ab REF [--repeats 3] [--suite data/suites/thesis.json]

checks ``REF`` (a commit, branch or tag) out into a temporary git worktree and starts two
worker processes, one importing this checkout's ``litebot`` and one the worktree's, each with
its own ``data/demos`` and suite. They run each trial in turn, as ``litebot eval`` does
(``litebot.evaluate.run_trial``: the world in a process of its own, the default preset), one at
a time so that they never share the two cores. The order alternates every trial (this, ref;
ref, this; ...), so that a machine that drifts in speed falls on both alike. It prints each
trial's align time for both, the median over every trial and repeat for each, the ratio of
the medians (``ref / this``: above 1, this checkout aligns faster) and the machine's speed probe
before and after. Success is printed too: a speed-up that loses trials is no speed-up.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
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


# -- side by side with another commit ----------------------------------------------------------

def _worker(tree: str, suite: str, preset: str) -> int:
    """``--worker``: run trial ids read from stdin with ``tree``'s litebot; one JSON line each."""
    sys.path.insert(0, tree)
    import litebot
    from litebot import evaluate
    from litebot.scenes import load_suite

    if not Path(litebot.__file__).resolve().is_relative_to(Path(tree).resolve()):
        raise SystemExit(f"the worker for {tree} imported litebot from {litebot.__file__}")
    trials = load_suite(Path(tree) / suite)
    demos = str(Path(tree) / "data/demos")
    poses = evaluate.demo_object_poses()
    run = evaluate.RunSpec(preset)
    print(json.dumps({"ready": litebot.__file__}), flush=True)
    for line in sys.stdin:
        out = evaluate.run_trial(trials[line.strip()], run, demos, poses)
        t = out["trial"]
        print(json.dumps({k: t.get(k) for k in ("id", "success", "align_seconds", "iterations")}), flush=True)
    return 0


class _Side:
    """One worker process of :func:`ab` and the rows it answered."""

    def __init__(self, name: str, tree: Path, suite: str, preset: str):
        self.name, self.rows = name, {}
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker", str(tree), "--suite", suite,
             "--preset", preset], cwd=tree, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
            env={**os.environ, "PYTHONPATH": str(tree)})
        self.ready = json.loads(self._line())["ready"]

    def _line(self) -> str:
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"the {self.name} worker exited with code {self.proc.wait()}")
        return line

    def run(self, trial: str) -> dict:
        self.proc.stdin.write(trial + "\n")
        self.proc.stdin.flush()
        row = json.loads(self._line())
        self.rows.setdefault(trial, []).append(row)
        return row

    def close(self):
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def ab(ref: str, suite: str, trials, repeats: int, preset: str = "default") -> dict:
    """Interleave this checkout and ``ref`` trial by trial; print and return the figures."""
    from litebot.evaluate import speed_probe_ms

    sha = subprocess.run(["git", "rev-parse", "--short", ref], cwd=ROOT, check=True, text=True,
                         capture_output=True).stdout.strip()
    tmp = Path(tempfile.mkdtemp(prefix="litebot-ab-"))
    tree = tmp / sha
    subprocess.run(["git", "worktree", "add", "--detach", "-q", str(tree), sha], cwd=ROOT, check=True)
    sides = []
    try:
        probes = [speed_probe_ms()]
        sides = [_Side("this", ROOT, suite, preset), _Side(sha, tree, suite, preset)]
        ids = list(trials) or list(_suite_ids(ROOT / suite))
        n = 0
        for r in range(repeats):
            for tid in ids:
                order = sides if n % 2 == 0 else sides[::-1]
                n += 1
                got = {s.name: s.run(tid) for s in order}
                print(f"{r + 1}/{repeats} {tid:12s} " + "  ".join(
                    f"{name} {row['align_seconds']:.3f} s {'ok' if row['success'] else 'FAIL'}"
                    for name, row in got.items()), flush=True)
        probes.append(speed_probe_ms())
    finally:
        for s in sides:
            s.close()
        subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, check=False)
        shutil.rmtree(tmp, ignore_errors=True)
    medians = {s.name: float(np.nanmedian([row["align_seconds"] for rows in s.rows.values() for row in rows]))
               for s in sides}
    wins = {s.name: sum(row["success"] for rows in s.rows.values() for row in rows) for s in sides}
    total = sum(len(rows) for rows in sides[0].rows.values())
    ratio = medians[sha] / medians["this"]
    print(f"align median: this {medians['this']:.3f} s ({wins['this']}/{total} succeeded), "
          f"{sha} {medians[sha]:.3f} s ({wins[sha]}/{total}); ratio {sha} / this = {ratio:.2f}")
    print(f"machine speed probe: {probes[0]:.0f} ms before, {probes[1]:.0f} ms after "
          f"(litebot.evaluate.speed_probe_ms)")
    return {"ref": sha, "medians": medians, "successes": wins, "trials": total, "ratio": ratio,
            "probe_ms": probes, "rows": {s.name: s.rows for s in sides}}


def _suite_ids(path: Path):
    from litebot.scenes import load_suite

    return [t.id for t in load_suite(path)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--trials", default=None,
                    help=f"comma-separated trial ids (default {','.join(TRIALS)}; with --ab, every trial)")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--json", help="write the rows to this file")
    ap.add_argument("--ab", metavar="REF", help="run side by side with this commit (see above)")
    ap.add_argument("--suite", default="data/suites/thesis.json", help="with --ab: the suite, relative to each tree")
    ap.add_argument("--preset", default="default", help="with --ab: the preset both run")
    ap.add_argument("--worker", metavar="TREE", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return _worker(args.worker, args.suite, args.preset)
    if args.ab:
        out = ab(args.ab, args.suite, args.trials.split(",") if args.trials else [], args.repeats, args.preset)
        if args.json:
            Path(args.json).write_text(json.dumps(out, indent=1, default=str))
        return 0
    args.trials = args.trials or ",".join(TRIALS)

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
