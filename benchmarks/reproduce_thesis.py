"""Reproduce Table 4.2 and Figure 4.6 (thesis 4.2) and the 4.3 figures in one command.

Runs ``data/suites/thesis.json`` with the ``thesis`` preset under each of the eight keypoint
methods of Table 4.2, and with the ``default`` preset, then writes next to each sweep's own
files a ``comparison.md``: our success rate per method beside the thesis's (data/thesis_results.json),
and our peak memory and alignment time beside its 874 MiB / 6.58 GiB and 6.11 s.

    python benchmarks/reproduce_thesis.py --jobs 2 --out out/reproduce [--resume]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from litebot.evaluate import METHODS, run_label, run_sweep  # noqa: E402


def comparison(thesis_run: dict, default_run: dict, thesis: dict) -> str:
    rows = ["| run | ours: success | thesis Table 4.2: success | ours: peak RSS (MiB) | ours: align median (s) |",
            "|---|---|---|---|---|"]
    for results in (thesis_run, default_run):
        for run in results["runs"]:
            s = run["summary"]
            ref = thesis["table_4_2"]["methods"].get(run["method"]) if run["preset"] == "thesis" else None
            theirs = "-" if ref is None else f"{100 * ref['success_rate']:.0f}%"
            rows.append(f"| {run_label(run, [run])} | {100 * s['success_rate']:.0f}% "
                        f"({s['successes']}/{s['trials']}) | {theirs} "
                        f"| {s['peak_rss_mib']:.0f} | {s['align_seconds_median']:.2f} |")
    mem, t = thesis["memory"], thesis["time"]
    rows.append("")
    rows.append(f"Thesis 4.3: peak {mem['peak_rss_gib_with_vit']} GiB with the ViT, "
                f"{mem['peak_rss_mib_fixed_demo']} MiB with the demonstration named; "
                f"{t['align_seconds_mean']} s mean from live image to aligned.")
    return "\n".join(rows) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default=str(ROOT / "data" / "suites" / "thesis.json"))
    parser.add_argument("--demos", default=str(ROOT / "data" / "demos"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--limit", type=int, default=None)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--out", default="out/reproduce")
    args = parser.parse_args(argv)
    out = Path(args.out)
    common = dict(jobs=args.jobs, demos=args.demos, limit=args.limit, resume=args.resume, force=args.force)
    thesis_run = run_sweep(args.suite, out / "thesis", presets=["thesis"], methods=list(METHODS), **common)
    default_run = run_sweep(args.suite, out / "default", presets=["default"], **common)
    thesis = json.loads((ROOT / "data" / "thesis_results.json").read_text())
    text = comparison(thesis_run, default_run, thesis)
    (out / "comparison.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
