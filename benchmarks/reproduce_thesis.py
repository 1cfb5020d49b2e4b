"""Reproduce Table 4.2 and Figure 4.6 (thesis 4.2) and the 4.3 figures in one command.

Three sweeps of ``data/suites/thesis.json``, each in its own folder under ``--out``:

- ``thesis/``: the ``thesis`` preset under each of the eight keypoint methods of Table 4.2, in
  the thesis's own setting: a flat grey table (its images show one), 1024 x 1024 TinyRenderer
  images (its preset's camera, and no shadows: PyBullet's EGL plugin draws them whatever
  ``shadow=0`` says). Its demonstrations are recorded into ``--thesis-demos`` by
  ``data/record_demos.py --table grey --renderer tiny --size 1024`` when that folder has none.
- ``thesis-on-ours/``: the ``thesis`` preset with its own method (ORB + GMS + filter) on our
  corpus (``data/demos``: wood-textured table, 512 px EGL), to show what the setting does to it;
- ``default/``: our ``default`` preset on our corpus.

Then writes ``comparison.md``: each run's success beside the thesis's (data/thesis_results.json),
and memory (LiteBot's process, the simulator's, both) and alignment time beside 4.3's
874 MiB / 6.58 GiB and 6.11 s.

    python benchmarks/reproduce_thesis.py --jobs 2 --out out/reproduce [--resume | --force]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from litebot.evaluate import METHODS, format_value, run_label, run_sweep  # noqa: E402
from litebot.viz.evaluate import write_success_png  # noqa: E402
from litebot.report import resources_comparison  # noqa: E402

#: How the thesis's setting is recorded (data/record_demos.py's options).
THESIS_SETTING = ["--table", "grey", "--renderer", "tiny", "--size", "1024"]


def comparison(sweeps, thesis: dict) -> str:
    """``sweeps``: (setting label, results) pairs; one markdown row per run."""
    rows = ["| run | setting | ours: success | thesis Table 4.2: success | LiteBot's process, peak "
            "RSS (MiB) | simulator's (MiB) | both (MiB) | align median (s) |",
            "|---|---|---|---|---|---|---|---|"]
    for setting, results in sweeps:
        for run, memory in zip(results["runs"], resources_comparison(results)):
            s = run["summary"]
            ref = thesis["table_4_2"]["methods"].get(run["method"]) if run["preset"] == "thesis" else None
            theirs = "-" if ref is None else f"{100 * ref['success_rate']:.0f}%"
            mib = " | ".join(format_value(x, ".0f") for x in (
                memory.peak_rss_mib, memory.simulator_peak_rss_mib, memory.total_peak_rss_mib))
            rows.append(f"| {run_label(run, [run])} | {setting} | {100 * s['success_rate']:.0f}% "
                        f"({s['successes']}/{s['trials']}) | {theirs} | {mib} "
                        f"| {s['align_seconds_median']:.2f} |")
    mem, t = thesis["memory"], thesis["time"]
    rows.append("")
    rows.append(f"Thesis 4.3: peak {mem['peak_rss_gib_with_vit']} GiB with the ViT, "
                f"{mem['peak_rss_mib_fixed_demo']} MiB with the demonstration named (both include "
                f"its simulator); {t['align_seconds_mean']} s mean from live image to aligned.")
    return "\n".join(rows) + "\n"


def thesis_corpus(folder: Path) -> Path:
    """The demonstrations in the thesis's setting, recorded into ``folder`` unless already there."""
    if any(folder.glob("*/demo.json")):
        return folder
    sys.path.insert(0, str(ROOT / "data"))
    import record_demos

    print(f"recording the demonstrations in the thesis's setting into {folder} ...", flush=True)
    if record_demos.main([*THESIS_SETTING, "--out", str(folder)]) != 0:
        raise SystemExit("recording the thesis-setting demonstrations failed a replay check")
    return folder


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default=str(ROOT / "data" / "suites" / "thesis.json"))
    parser.add_argument("--demos", default=str(ROOT / "data" / "demos"),
                        help="our corpus, for default and thesis-on-ours")
    parser.add_argument("--thesis-demos", default=None,
                        help="corpus in the thesis's setting (default: OUT/thesis-demos, recorded if empty)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--limit", type=int, default=None)
    parser.add_argument("--resume", action="store_true")
    parser.add_argument("--force", action="store_true")
    parser.add_argument("--out", default="out/reproduce")
    args = parser.parse_args(argv)
    out = Path(args.out)
    thesis_demos = thesis_corpus(Path(args.thesis_demos) if args.thesis_demos else out / "thesis-demos")
    common = dict(jobs=args.jobs, limit=args.limit, resume=args.resume, force=args.force)
    sweeps = [
        ("grey table, 1024 px TinyRenderer (the thesis's)",
         run_sweep(args.suite, out / "thesis", presets=["thesis"], methods=list(METHODS),
                   demos=thesis_demos, **common)),
        ("wood table, 512 px EGL (ours)",
         run_sweep(args.suite, out / "thesis-on-ours", presets=["thesis"], demos=args.demos, **common)),
        ("wood table, 512 px EGL (ours)",
         run_sweep(args.suite, out / "default", presets=["default"], demos=args.demos, **common)),
    ]
    for (_, results), folder in zip(sweeps, ("thesis", "thesis-on-ours", "default")):
        write_success_png(results, out / folder)  # Figure 4.6 of each, as litebot eval draws it
    thesis = json.loads((ROOT / "data" / "thesis_results.json").read_text())
    text = comparison(sweeps, thesis)
    (out / "comparison.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
