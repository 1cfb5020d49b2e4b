"""The noise study of thesis 4.1 in full, on the simulator's exact correspondences.

For each object of Table 4.1 this captures the demonstration and the live scene from the
demonstration's start pose (``litebot.sim.groundtruth``), then runs Algorithm 1 under coordinate
noise (4.1.1, Figure 4.1) and pixel noise (4.1.2, Figure 4.3), 1,000 runs per level, and prints:

1. mean translation and rotation error per noise level per object, with the thesis's hand-marked
   keypoint count (Table 4.1) and with every correspondence;
2. the slope of translation error against noise per keypoint count, whether it falls as keypoints
   are added (the thesis: "the gradient of each line is inversely proportional to the number of
   keypoints"), and the exponent a of slope ~ k^a.

    .venv/bin/python benchmarks/noise_study.py [--size 1024] [--runs 1000] [--n 200] [--figures DIR]
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from litebot import noise  # noqa: E402
from litebot.scenes import OBJECT_NAMES  # noqa: E402
from litebot.sim.groundtruth import THESIS_KEYPOINTS, ground_truth  # noqa: E402

UNITS = {"coordinate": ("m", 1.0), "pixel": ("px@1024", 1.0)}


def print_curves(title, curves):
    levels = curves[0].levels
    unit = UNITS[curves[0].kind][0]
    print(f"\n{title}")
    head = "".join(f"{x:>9.3g}" for x in levels)
    print(f"{'object':<8}{'k':>5}  {'noise (' + unit + ')':<12}{head}")
    for c in curves:
        print(f"{c.name:<8}{c.keypoints:>5}  {'d (mm)':<12}" + "".join(f"{1e3 * v:>9.2f}" for v in c.translation_m)
              + f"   slope {c.translation_fit[0]:.4g} m/{unit}")
        print(f"{'':<13}  {'theta (deg)':<12}" + "".join(f"{v:>9.2f}" for v in c.rotation_deg))


def print_slopes(title, tables):
    print(f"\n{title}")
    ks = sorted({int(k) for t in tables.values() for k in t.keypoints})
    print(f"{'object':<8}" + "".join(f"{'k=' + str(k):>11}" for k in ks) + f"{'falls':>8}{'k^a: a':>9}")
    for name, t in tables.items():
        by_k = dict(zip(t.keypoints.tolist(), t.slopes))
        cells = "".join(f"{by_k[k]:>11.4g}" if k in by_k else f"{'-':>11}" for k in ks)
        print(f"{name:<8}{cells}{str(t.decreasing):>8}{t.exponent:>9.2f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=1024, help="wrist image size, pixels (thesis: 1024)")
    ap.add_argument("--runs", type=int, default=1000, help="runs per noise level (thesis 4.1.2: 1000)")
    ap.add_argument("--n", type=int, default=200, help="exact correspondences per object")
    ap.add_argument("--renderer", default="auto", choices=("auto", "egl", "tiny"))
    ap.add_argument("--keypoints", type=int, nargs="+", default=list(noise.KEYPOINT_COUNTS))
    ap.add_argument("--figures", type=Path, help="also save Figures 4.1, 4.3 and the slopes here")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    gts = {name: ground_truth(name, n=args.n, image_size=args.size, renderer=args.renderer)
           for name in OBJECT_NAMES}
    t1 = time.perf_counter()
    print(f"exact correspondences at {args.size} px: "
          + ", ".join(f"{n} {g.count}" for n, g in gts.items()) + f" ({t1 - t0:.1f} s)")

    curves, tables = {}, {}
    for kind in ("coordinate", "pixel"):
        thesis_k = [noise.noise_curve(g, kind, runs=args.runs, keypoints=THESIS_KEYPOINTS[n])
                    for n, g in gts.items()]
        every = [noise.noise_curve(g, kind, runs=args.runs) for g in gts.values()]
        fig = "4.1" if kind == "coordinate" else "4.3"
        print_curves(f"{kind} noise (Figure {fig}), thesis keypoint counts, {args.runs} runs", thesis_k)
        print_curves(f"{kind} noise (Figure {fig}), all correspondences, {args.runs} runs", every)
        tables[kind] = {n: noise.keypoint_study(g, kind, keypoints=args.keypoints, runs=args.runs)
                        for n, g in gts.items()}
        print_slopes(f"{kind} noise: translation slope per keypoint count", tables[kind])
        rot_max = 0.02 if kind == "coordinate" else 30.0
        rot = {n: noise.keypoint_study(g, kind, keypoints=args.keypoints, runs=args.runs,
                                       metric="rotation", max_level=rot_max)
               for n, g in gts.items()}
        print_slopes(f"{kind} noise: rotation slope (deg per unit, levels <= {rot_max}) per keypoint count",
                     rot)
        curves[kind] = (thesis_k, every)
    t2 = time.perf_counter()

    falls = {kind: all(t.decreasing for t in tabs.values()) for kind, tabs in tables.items()}
    expo = {kind: np.mean([t.exponent for t in tabs.values()]) for kind, tabs in tables.items()}
    print("\nDoes the translation slope fall as keypoints are added?")
    for kind in falls:
        print(f"  {kind:<10} {'yes' if falls[kind] else 'no'} for every object; "
              f"mean exponent a = {expo[kind]:.2f} (inversely proportional would be -1)")
    print(f"\nstudy time {t2 - t1:.1f} s, captures {t1 - t0:.1f} s")

    if args.figures:
        from litebot.viz.noise import sensitivity_figure, slope_figure

        args.figures.mkdir(parents=True, exist_ok=True)
        for kind, (thesis_k, _every) in curves.items():
            name = "figure_4_1.png" if kind == "coordinate" else "figure_4_3.png"
            sensitivity_figure(thesis_k).savefig(args.figures / name, dpi=100)
        slope_figure({f"{k} noise": v for k, v in tables.items()}).savefig(
            args.figures / "slopes.png", dpi=100)
        print(f"figures in {args.figures}")


if __name__ == "__main__":
    main()
