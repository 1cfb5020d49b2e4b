"""Time each stage of litebot.estimate.estimate_motion on the thesis's five objects.

For each image size, each object's demo/live pair (tests/test_estimate.py's scenes: Table 4.1's
motions, one wrist pose 0.7 m above the midpoint) is rendered, the demonstration is prepared
once (prepare_demo, not timed: it is done once per demonstration) and the live side is estimated
``--repeats`` times, the objects taking turns. Prints the median seconds of each stage as a
markdown table, with the total of every stage after the render, then per object the matches
after each stage and the errors of the estimated motion (translation of the object's origin;
rotation raw and symmetry-aware), and a last line with the median and worst object's total per
size against issue 4's target for the worst object (30 ms at 512, 60 ms at 1024) and issue 13's
for the median over the objects (15 ms at 512). Two untimed warm-up rounds precede the repeats.

The machine is shared and its speed drifts (up to twice over tens of minutes), so the run is
framed by :func:`litebot.evaluate.speed_probe_ms`, the brute-force matching that issue 4 timed
at 114 ms when it set its targets. The last lines give the probe before and after, the ratio of
their mean to 114 ms, and the totals divided by that ratio: what the run would have measured at
the speed the targets were set at. Both verdicts are printed; the measured one is the figure.

``--set NAME=VALUE`` (repeatable) changes a field of :class:`litebot.estimate.EstimateConfig` for
the run, dotted into its dicts as ``litebot eval --set`` reads them (e.g.
``--set features.fastThreshold=3``), so a candidate cut is timed and its errors shown by the same
command; the defaults are the figure.

    .venv/bin/python benchmarks/vision_stages.py [--sizes 512 1024] [--repeats 15] [--warmup 2]
        [--set NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from litebot.estimate import EstimateConfig, estimate_motion, prepare_demo  # noqa: E402
from litebot.evaluate import REFERENCE_PROBE_MS, speed_probe_ms  # noqa: E402
from litebot.settings import SettingError, parse_setting, with_setting  # noqa: E402
from tests.test_estimate import CASES, motion_errors, scene_pair  # noqa: E402

#: Issue 4's budget for every stage after the render, ms, per image size: the worst object's.
TARGET_MS = {512: 30.0, 1024: 60.0}
#: Issue 13's: the median over the five objects, ms, per image size.
MEDIAN_TARGET_MS = {512: 15.0}

STAGES = ("foreground", "orb", "matching", "gms", "segmentation", "outlier", "lifting", "solve",
          "cloud", "icp", "free_space")


def run(size: int, repeats: int, config: EstimateConfig, warmup: int = 2):
    scenes = {}
    for name in CASES:
        t0 = time.perf_counter()
        (obs_demo, obs_live), poses = scene_pair(name, image_size=size)
        render = obs_live.meta.get("render_seconds", (time.perf_counter() - t0) / 2)
        scenes[name] = (obs_demo, obs_live, poses, render, prepare_demo(obs_demo, config))
    # the objects take turns, repeat by repeat: this machine's speed drifts over tens of seconds,
    # and a slow spell then falls on every object alike instead of on whichever ran in it
    runs = {name: [] for name in scenes}
    for i in range(warmup + repeats):  # the first calls pay for imports, allocations, OpenCV's set-up
        for name, (obs_demo, obs_live, _, _, demo) in scenes.items():
            est = estimate_motion(obs_demo, obs_live, config, demo)
            if i >= warmup:
                runs[name].append(est)
    rows = {}
    for name, (_, _, (X_demo, X_live), render, _) in scenes.items():
        est = runs[name][-1]
        med = {k: float(np.median([r.seconds.get(k, 0.0) for r in runs[name]])) for k in STAGES}
        med["total"] = float(np.median([r.seconds["total"] for r in runs[name]]))
        rows[name] = (render, med, est, motion_errors(name, est.X_motion, X_demo, X_live))
    return rows


def print_tables(size: int, rows) -> None:
    ms = lambda s: f"{1000 * s:.1f}"  # noqa: E731
    print(f"\n### {size} x {size}: median ms per stage\n")
    print("| object | render | " + " | ".join(STAGES) + " | total after render |")
    print("|---" * (len(STAGES) + 3) + "|")
    for name, (render, med, _, _) in rows.items():
        print(f"| {name} | {ms(render)} | " + " | ".join(ms(med[k]) for k in STAGES)
              + f" | **{ms(med['total'])}** |")
    print(f"\n### {size} x {size}: counts per stage and errors\n")
    print("| object | counts | inliers | decided | t err mm | rot deg | sym rot deg |")
    print("|---|---|---|---|---|---|---|")
    for name, (_, _, est, (t, rot, sym)) in rows.items():
        counts = ", ".join(f"{k} {v}" for k, v in est.counts.items() if k != "inliers")
        print(f"| {name} | {counts} | {est.n_inliers} | {est.decided} | {1000 * t:.1f} | "
              f"{rot:.1f} | {sym:.1f} |")


def _setting(text: str) -> tuple:
    try:
        return parse_setting(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def estimate_config(settings=()) -> EstimateConfig:
    """The default :class:`EstimateConfig` with each ``(name, value)`` of ``settings`` set, names
    dotted as :func:`litebot.settings.with_setting` reads them; :class:`SettingError` for an
    unknown one."""
    config = EstimateConfig()
    for name, value in settings:
        config = with_setting(config, name, value)
    return config


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[512, 1024])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--set", type=_setting, action="append", default=[], metavar="NAME=VALUE",
                    help="an EstimateConfig field for this run, e.g. features.fastThreshold=3")
    args = ap.parse_args(argv)
    try:
        config = estimate_config(args.set)
    except SettingError as e:
        ap.error(f"--set: {e}")
    if args.set:
        print("settings: " + ", ".join(f"{name}={value!r}" for name, value in args.set))
    probe = [speed_probe_ms()]
    worst, median = {}, {}
    summary = []
    for size in args.sizes:
        rows = run(size, args.repeats, config, args.warmup)
        print_tables(size, rows)
        totals = [1000 * med["total"] for _, med, _, _ in rows.values()]
        worst[size], median[size] = max(totals), float(np.median(totals))
        summary.append(f"{median[size]:.1f} ms median{_verdict(size, median[size], MEDIAN_TARGET_MS)}, "
                       f"{max(totals):.1f} ms worst object at {size}{_verdict(size, max(totals))}")
    probe.append(speed_probe_ms())
    ratio = float(np.mean(probe)) / REFERENCE_PROBE_MS
    print("\ntotal after render: " + "; ".join(summary))
    print(f"machine speed probe: {probe[0]:.0f} ms before, {probe[1]:.0f} ms after, against "
          f"{REFERENCE_PROBE_MS:.0f} ms when the targets were set: {ratio:.2f} times as slow")
    print("at that speed (measured / ratio): " + "; ".join(
        f"{median[size] / ratio:.1f} ms median{_verdict(size, median[size] / ratio, MEDIAN_TARGET_MS)}, "
        f"{w / ratio:.1f} ms worst object at {size}{_verdict(size, w / ratio)}"
        for size, w in worst.items()))


def _verdict(size: int, ms: float, targets: dict = TARGET_MS) -> str:
    target = targets.get(size)
    return "" if target is None else f" (target {target:.0f}: {'met' if ms <= target else 'not met'})"


if __name__ == "__main__":
    main()
