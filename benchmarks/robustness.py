"""Robustness to the simulated sim-to-real gap (thesis 5.5): success against each knob's size.

Runs the default preset on the five trial-1 poses of ``data/suites/thesis.json`` (the thesis's
live poses of Table 4.1: lego-1, mug-1, ball-1, jenga-1, domino-1) with each knob of
``litebot.sim.perturb`` at its levels (``litebot.report.DEFAULT_GRID``) and the others at zero,
then prints the table (success, mean d, theta and symmetric theta per level) and writes it, with
the curves' figure, into ``--out``. With ``--suite FILE`` (a generated one, ``litebot suite``) every
trial of that suite runs unless ``--ids`` names some; ``--levels mid`` runs only the unperturbed
baseline and each knob at its middle level (RGB noise 8, depth noise 2 mm, light 45 degrees, mount
error 2 mm / 0.2 degrees).

    python benchmarks/robustness.py --jobs 2 --out out/robustness [--preset thesis] [--resume]
    python benchmarks/robustness.py --suite fresh.json --levels mid --jobs 2 --out out/robust-fresh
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
from litebot.scenes import load_suite  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--suite", help="suite file (default: the trial-1 poses of data/suites/thesis.json)")
    p.add_argument("--ids", nargs="+", help="trials of --suite to run (default: all of a given suite)")
    p.add_argument("--levels", choices=["all", "mid"], default="all",
                   help="every level of each knob, or the baseline and each knob's middle level")
    p.add_argument("--preset", default="default")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--demos", default=str(ROOT / "data" / "demos"))
    p.add_argument("--resume", action="store_true", help="keep the finished trials of an earlier run in --out")
    p.add_argument("--out", default="out/robustness")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.suite is None:
        args.suite, args.ids = str(ROOT / "data" / "suites" / "thesis.json"), args.ids or list(report.TRIAL_1_IDS)
    if args.ids is None:
        args.ids = [t.id for t in load_suite(args.suite)]
    suite = report.write_subsuite(args.suite, args.ids, out / "suite.json")
    grid = report.DEFAULT_GRID
    if args.levels == "mid":
        grid = {knob: levels[:2] for knob, levels in grid.items()}
    t0 = time.perf_counter()
    points = report.robustness_sweep(suite, out, grid=grid, preset=args.preset, jobs=args.jobs, seed=args.seed,
                                     demos=args.demos, demo_poses=demo_object_poses(),
                                     force=not args.resume, progress=True)
    table = report.robustness_markdown(points)
    print(table)
    shown = ", ".join(args.ids) if len(args.ids) <= 10 else f"{len(args.ids)} of {args.suite}"
    print(f"{args.preset} preset, trials {shown}, seed {args.seed}: "
          f"{time.perf_counter() - t0:.0f} s")
    (out / "robustness.md").write_text(table)
    from litebot.viz.evaluate import robustness_figure
    robustness_figure(report.robustness_curves(points), report.KNOBS, figsize=(12, 3)).savefig(
        out / "robustness.png", dpi=120, bbox_inches="tight")
    print(f"wrote {out / 'robustness.md'}, {out / 'robustness.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
