"""Robustness to the simulated sim-to-real gap (thesis 5.5): success against each knob's size.

Runs the default preset on the five trial-1 poses of ``data/suites/thesis.json`` (the thesis's
live poses of Table 4.1: lego-1, mug-1, ball-1, jenga-1, domino-1) with each knob of
``litebot.sim.perturb`` at its levels (``litebot.report.DEFAULT_GRID``) and the others at zero,
then prints the table (success, mean d, theta and symmetric theta per level) and writes it, with
the curves' figure, into ``--out``.

    python benchmarks/robustness.py --jobs 2 --out out/robustness [--preset thesis] [--resume]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from litebot import report  # noqa: E402
from litebot.evaluate import demo_object_poses  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suite", default=str(ROOT / "data" / "suites" / "thesis.json"))
    p.add_argument("--ids", nargs="+", default=list(report.TRIAL_1_IDS), help="trials of --suite to run")
    p.add_argument("--preset", default="default")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--demos", default=str(ROOT / "data" / "demos"))
    p.add_argument("--resume", action="store_true", help="keep the finished trials of an earlier run in --out")
    p.add_argument("--out", default="out/robustness")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    suite = report.write_subsuite(args.suite, args.ids, out / "suite.json")
    t0 = time.perf_counter()
    points = report.robustness_sweep(suite, out, preset=args.preset, jobs=args.jobs, seed=args.seed,
                                     demos=args.demos, demo_poses=demo_object_poses(),
                                     force=not args.resume, progress=True)
    table = report.robustness_markdown(points)
    print(table)
    print(f"{args.preset} preset, trials {', '.join(args.ids)}, seed {args.seed}: "
          f"{time.perf_counter() - t0:.0f} s")
    (out / "robustness.md").write_text(table)
    from litebot.viz.evaluate import robustness_figure
    robustness_figure(report.robustness_curves(points), report.KNOBS, figsize=(12, 3)).savefig(
        out / "robustness.png", dpi=120, bbox_inches="tight")
    print(f"wrote {out / 'robustness.md'}, {out / 'robustness.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
