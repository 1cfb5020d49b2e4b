"""How much of the second stage's wrist view the held object covers, and the success of the
two-object tasks, against where the wrist camera is mounted (thesis 5.1).

For each mount (``--mounts``, metres further up the wrist than the default,
``litebot.sim.world.camera_mount``), the three two-object demonstrations are recorded again with
that mount by ``data/record_demos.py``'s recipes (the same end-effector poses: only the camera
moves) into a scratch folder, and ``litebot.evaluate.run_sweep`` runs the first ``--per-task``
trials of each two-object task of ``--suite`` on them, the simulated arm built with the same
mount. From each trial's second stage it reads the share of the image nearer than the held-object
depth (``litebot.stages.check_view``: the held object) at the stage's first look, and prints
per mount: the mean and largest share, how many second-stage views the held object covered
more than 10 % of or blocked (``view_blocked``), the success rate of each stage and of the whole
task, and each stage's alignment median. ``--json`` writes the rows.

    .venv/bin/python benchmarks/occlusion.py [--mounts 0 0.05 0.1] [--per-task 10]
                                             [--suite data/suites/multistage.json] [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "data"))

from litebot.demo import save  # noqa: E402
from litebot.evaluate import FELL_OFF, run_sweep  # noqa: E402
from litebot.report import occlusion_markdown  # noqa: E402
from litebot.scenes import MULTISTAGE_TASKS, load_suite  # noqa: E402

COVERS = 0.10  # a held object over this share of the image "covers" it


def _suite_subset(suite_path: Path, per_task: int, out: Path) -> Path:
    data = json.loads(Path(suite_path).read_text())
    counts, trials = {}, []
    for t in data["trials"]:
        if t["task"] in MULTISTAGE_TASKS and counts.get(t["task"], 0) < per_task:
            counts[t["task"]] = counts.get(t["task"], 0) + 1
            trials.append(t)
    out.write_text(json.dumps({**data, "name": f"{data.get('name', 'suite')}-occlusion",
                               "trials": trials}))
    return out


def _record_corpus(folder: Path, mount: float) -> Path:
    import record_demos  # data/record_demos.py: the recipes

    scenes = load_suite(ROOT / "data" / "suites" / "demos.json")
    for task in MULTISTAGE_TASKS:
        demo = record_demos.record(task, scenes[f"{task}-demo"], record_demos.RENDERER,
                                   record_demos.IMAGE_SIZE, camera_up_m=mount)
        save(demo, folder / task)
    return folder


def measure(mount: float, suite: Path, jobs: int, scratch: Path) -> dict:
    corpus = _record_corpus(scratch / f"demos-{mount:g}", mount)
    results = run_sweep(suite, scratch / f"eval-{mount:g}", jobs=jobs, demos=corpus,
                        overrides={"camera_up_m": mount}, progress=False, force=True)
    trials = [t for t in results["runs"][0]["trials"] if t.get("failure") != FELL_OFF]
    second = [t["stages"][1] for t in trials if len(t.get("stages") or []) > 1]
    shares = np.array([s["held_share"] for s in second if s.get("held_share") is not None])
    n_stages = max(len(t["stages"]) for t in trials)
    stage_rates = [np.mean([t["stages"][i]["success"] for t in trials]) for i in range(n_stages)]
    align = [float(np.median([t["stages"][i]["align_seconds"] for t in trials
                              if t["stages"][i].get("align_seconds") is not None] or [np.nan]))
             for i in range(n_stages)]
    return {"mount_m": mount, "trials": len(trials), "second_views": int(len(shares)),
            "held_share_mean": float(shares.mean()) if len(shares) else float("nan"),
            "held_share_max": float(shares.max()) if len(shares) else float("nan"),
            "covered": int(np.sum(shares > COVERS)),
            "blocked": sum(s["status"] == "view_blocked" for s in second),
            "stage_success": [float(r) for r in stage_rates],
            "success": float(np.mean([t["success"] for t in trials])),
            "stage_align_median_s": align}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mounts", type=float, nargs="+", default=[0.0, 0.05, 0.1])
    ap.add_argument("--per-task", type=int, default=10)
    ap.add_argument("--suite", type=Path, default=ROOT / "data" / "suites" / "multistage.json")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        suite = _suite_subset(args.suite, args.per_task, scratch / "suite.json")
        for mount in args.mounts:
            rows.append(measure(mount, suite, args.jobs, scratch))
            print(f"mount {mount:g} m: done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    print(occlusion_markdown(rows, COVERS))
    print(f"\n{sum(r['trials'] for r in rows)} trials in {time.perf_counter() - t0:.0f} s "
          f"(suite {args.suite}, the first {args.per_task} of each two-object task)")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
