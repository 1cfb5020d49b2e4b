"""Figures for demonstration retrieval (thesis 3.4, 5.4), and the live scenes they are drawn on.

:func:`live_cases` lists live scenes (Table 4.1's live poses, moved and turned variants, and
distractors beside the object); :func:`capture_live_views` builds them in the simulator (imported
lazily) and captures each from the demonstration's start pose and from one common look pose.
"""

from __future__ import annotations

import numpy as np

LOOK_XY, LOOK_HEIGHT = (0.5, 0.02), 0.65  # a common look pose above the table


def live_cases(variants: bool = True) -> dict:
    """Live scenes as trial JSON, keyed ``(task, kind)``.

    Kinds: ``"t41"`` (Table 4.1's live pose), ``"shift"`` (the demo pose moved by (+7, +7) cm and
    turned 90 degrees), ``"rot"`` (moved by (-5, +3) cm, turned -45 degrees), ``"distractor"``
    (another object beside the task's).
    """
    from litebot.sim.groundtruth import TABLE_4_1, drop_z

    def trial(name, x, y, yaw, distractors=()):
        return {"id": f"{name}-live", "task": name,
                "objects": [{"name": name, "position": [x, y, drop_z(name)], "euler": [0, 0, float(yaw)]}],
                "distractors": [{"name": n, "position": [a, b, drop_z(n)], "euler": [0, 0, 0]}
                                for n, a, b in distractors]}

    cases = {}
    for name, poses in TABLE_4_1.items():
        cases[name, "t41"] = trial(name, *poses["live"])
        if variants:
            dx, dy, dyaw = poses["demo"]
            cases[name, "shift"] = trial(name, dx + 0.07, dy + 0.07, dyaw + np.pi / 2)
            cases[name, "rot"] = trial(name, dx - 0.05, dy + 0.03, dyaw - np.pi / 4)
    if variants:
        cases["mug", "distractor"] = trial("mug", 0.5, 0.0, -np.pi / 6, [("lego", 0.62, 0.1)])
        cases["ball", "distractor"] = trial("ball", 0.5, 0.07, np.pi / 3, [("lego", 0.6, 0.1)])
        cases["jenga", "distractor"] = trial("jenga", 0.5, 0.0, np.pi / 3, [("ball", 0.6, -0.05)])
    return cases


def capture_live_views(corpus, cases: dict, image_size: int = 512, poses=("demo", "look")) -> dict:
    """Captures ``{(task, kind, pose): Observation}``: ``pose`` "demo" is the task's
    demonstration start pose (``corpus[task].context.X_WE``), "look" the common look pose."""
    from litebot.scenes import parse_trial
    from litebot.sim.world import World, start_pose

    look = start_pose(LOOK_XY, height=LOOK_HEIGHT)
    out = {}
    for (task, kind), data in cases.items():
        with World.from_trial(parse_trial(data), image_size=image_size) as world:
            for pose in poses:
                world.move_to(corpus[task].context.X_WE if pose == "demo" else look, teleport=True)
                out[task, kind, pose] = world.capture()
    return out


def similarity_figure(S: np.ndarray, rows, cols, title: str, truth=None, ax=None):
    """Heat map of scores, live views (rows) against demonstrations (columns); the best of each
    row is boxed, green when it is ``truth[row]``, red otherwise."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=(1.0 + 0.9 * len(cols), 0.8 + 0.32 * len(rows)))
    im = ax.imshow(S, cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(cols)), cols, rotation=30)
    ax.set_yticks(range(len(rows)), [" ".join(map(str, r)) if isinstance(r, tuple) else r for r in rows],
                  fontsize=7)
    for i, row in enumerate(S):
        j = int(np.argmax(row))
        good = truth is None or cols[j] == truth[i]
        ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, lw=2,
                                   ec="lime" if good else "red"))
        for k, v in enumerate(row):
            ax.text(k, i, f"{v:.2f}", ha="center", va="center", fontsize=6,
                    color="white" if v < 0.6 * S.max() else "black")
    ax.set_title(title, fontsize=9)
    ax.figure.colorbar(im, ax=ax, fraction=0.03)
    ax.figure.tight_layout()
    return ax.figure


def blobs_figure(obs, blobs, ranking=None, ax=None):
    """The live image with each foreground blob outlined and numbered (the retrieval's objects)."""
    import cv2
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(3.2, 3.2))
    ax.imshow(obs.rgb)
    for b in range(1, int(blobs.labels.max()) + 1):
        m = (blobs.labels == b).astype(np.uint8)
        contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        for c in contours:
            ax.plot(c[:, 0, 0], c[:, 0, 1], "-", color="magenta", lw=1)
        r, cidx = np.nonzero(m)
        ax.text(cidx.mean(), r.mean(), str(b), color="white", fontsize=9, ha="center")
    if ranking is not None:
        ax.set_title(f"{ranking.best} ({ranking.best_score:.2f})", fontsize=9)
    ax.axis("off")
    return ax.figure


def score_parts(ranking, names, rerank_weight: float):
    """Each demonstration's classical score split into what the shortlist and the ORB + GMS
    re-rank gave it (:func:`litebot.retrieval.retrieve`, stages 3 and 4).

    Parameters
    ----------
    ranking : litebot.retrieval.Ranking
        A ``method="classical"`` ranking; its ``detail`` holds the shortlist scores (corpus
        order) and the GMS match counts of the re-ranked demonstrations.
    names : sequence of str
        The corpus's demonstration names, in the corpus's order (that of
        ``ranking.detail["shortlist"]``).
    rerank_weight : float
        The ``RetrievalOptions.rerank_weight`` the ranking was made with (``beta``).

    Returns
    -------
    shortlist : ndarray of shape (N,)
        ``(1 - beta) * shortlist`` when the re-rank ran, the shortlist score otherwise.
    rerank : ndarray of shape (N,)
        ``beta * n / (n + GMS_HALF)`` for the re-ranked demonstrations, 0 for the rest.
    matches : ndarray of shape (N,), int
        The GMS-consistent ORB matches ``n``; -1 where the demonstration was not re-ranked.

    ``shortlist + rerank`` is ``ranking.score_of(name)``, name by name.
    """
    from litebot.retrieval import GMS_HALF

    short = np.asarray(ranking.detail["shortlist"], float)
    gms = ranking.detail.get("gms") or {}
    matches = np.array([gms.get(i, -1) for i in range(len(names))], int)
    if not gms:  # no re-rank ran (switched off, or nothing in view)
        return short, np.zeros_like(short), matches
    n = matches.clip(min=0)
    rerank = np.where(matches >= 0, rerank_weight * n / (n + GMS_HALF), 0.0)
    return (1.0 - rerank_weight) * short, rerank, matches


def draw_scores(ax, ranking, names, rerank_weight: float, truth=None):
    """Horizontal stacked bars of each demonstration's score (:func:`score_parts`): the
    shortlist's share, the re-rank's beside it with its match count, the best boxed (green
    when it is ``truth``, red otherwise)."""
    short, rerank, matches = score_parts(ranking, names, rerank_weight)
    y = np.arange(len(names))[::-1]
    ax.barh(y, short, color="tab:blue", label="shortlist (colour, shape, place)")
    ax.barh(y, rerank, left=short, color="tab:orange", label="re-rank (ORB + GMS)")
    best = names.index(ranking.best)
    total = short + rerank
    ax.barh(y[best], total[best], fill=False, lw=2,
            ec="tab:green" if truth in (None, ranking.best) else "tab:red")
    for yi, t, m in zip(y, total, matches):
        ax.text(t + 0.01, yi, f"{t:.2f}" + (f"  n={m}" if m >= 0 else ""), va="center", fontsize=7)
    ax.set_yticks(y, names, fontsize=8)
    ax.set_xlim(0, max(1.0, 1.15 * total.max()))
    ax.set_xlabel("score", fontsize=8)
    ax.tick_params(axis="x", labelsize=7)
    ax.legend(fontsize=6, loc="lower right")
    return ax
