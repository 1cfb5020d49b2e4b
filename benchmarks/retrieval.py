"""Demonstration retrieval (thesis 3.4, 4.3, 5.3, 5.4): accuracy, time over 1,000 demonstrations,
and peak memory of the classical method against DINO.

    python benchmarks/retrieval.py                     # all of it (DINO with random ViT-B/8)
    python benchmarks/retrieval.py --only classical    # peak RSS of a classical-only process
    python benchmarks/retrieval.py --only dino         # peak RSS of a DINO-only process

1. Accuracy on the five Table 4.1 live views (captured from the demonstration's start pose and
   from a common look pose) for each method. DINO runs with *random* weights (none can be
   downloaded here), so its choice is near chance: it measures the plumbing and the memory, not
   DINO; pass ``--vit-weights PATH`` for a real checkpoint.
2. Time of the shortlist stage over 1,000 synthetic demonstrations: the five demonstrations'
   cached descriptors copied 200 times each with noise, as pre-computed embeddings (5.3) would be
   read from disk.
3. Peak RSS (``ru_maxrss``) of the process at the end of each method; the simulator captures the
   live views in a child process, so it is not counted.
"""

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _capture(demos_dir):
    from litebot.demo import load_corpus
    from litebot.viz.retrieval import capture_live_views, live_cases

    return capture_live_views(load_corpus(demos_dir), live_cases(variants=False))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", choices=("classical", "dino"))
    ap.add_argument("--vit-weights", help="a DINO checkpoint; default: a random ViT-B/8 saved to /tmp")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    warnings.simplefilter("ignore")

    from litebot.demo import load_corpus
    from litebot.retrieval import (describe_blobs, retrieve, shortlist_scores, N_COLOUR)

    tmp = Path(tempfile.mkdtemp(prefix="litebot-retrieval-"))
    shutil.copytree(ROOT / "data" / "demos", tmp / "demos")  # caches go to the copy
    corpus = load_corpus(tmp / "demos")
    # the simulator runs in a child process, so this one's peak RSS is retrieval's alone
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        lives = pool.submit(_capture, str(tmp / "demos")).result()
    print(f"captured {len(lives)} live views in a child process; peak RSS so far {rss_mb():.0f} MB")

    methods = [args.only] if args.only else ["classical", "dino"]
    options = {"classical": {}, "dino": {"threads": args.threads}}
    if "dino" in methods:
        weights = args.vit_weights
        if weights is None:
            import torch

            from litebot import vit

            torch.manual_seed(0)
            weights = "/tmp/litebot_random_dino_vitbase8.pth"
            if not os.path.exists(weights):
                torch.save(vit.build_vit("vit_base8").state_dict(), weights)
            print(f"DINO: RANDOM ViT-B/8 weights saved to {weights}: expect chance accuracy")
        options["dino"]["vit_weights"] = weights

    for method in methods:
        t0 = time.perf_counter()
        hits, lines = 0, []
        for (task, kind, pose), obs in lives.items():
            r = retrieve(corpus, obs, method, **options[method])
            hits += r.best == task
            lines.append(f"  {task:7s} {pose:5s} -> {r.best:7s} {r.best_score:.3f}"
                         f"{'' if r.best == task else '   WRONG'}")
        print(f"{method}: {hits}/{len(lives)} correct ({time.perf_counter() - t0:.1f} s, first call "
              f"computes the cached descriptors); peak RSS {rss_mb():.0f} MB")
        print("\n".join(lines))

    if "classical" in methods:
        rng = np.random.default_rng(0)
        base = [describe_blobs(d.context) for d in corpus.demos]
        reps = 200
        colour = np.concatenate([np.repeat(b.colour, reps, 0) for b in base])
        colour = np.sqrt(np.clip(colour ** 2 + rng.normal(0, 0.01, colour.shape), 0, None))
        colour /= np.linalg.norm(colour, axis=1, keepdims=True)
        shape = np.concatenate([np.repeat(b.shape, reps, 0) for b in base])
        shape[:, :3] += rng.normal(0, 0.05, (len(shape), 3))
        owner = np.arange(len(colour))
        live = describe_blobs(lives["mug", "t41", "look"])
        times = []
        for _ in range(50):
            t0 = time.perf_counter()
            s = shortlist_scores(live, colour, shape, owner, len(colour))
            np.argsort(-s)[:3]
            times.append(time.perf_counter() - t0)
        print(f"shortlist over {len(colour)} demonstrations ({N_COLOUR}-bin colour + shape each): "
              f"median {np.median(times) * 1000:.2f} ms, max {np.max(times) * 1000:.2f} ms; "
              f"best is a copy of {corpus.demos[int(np.argmax(s)) // reps].name}")
    shutil.rmtree(tmp, ignore_errors=True)
    print(f"peak RSS of this process ({'+'.join(methods)}): {rss_mb():.0f} MB")


if __name__ == "__main__":
    main()
