"""The retrieval panel of notebook 08: the classical method's options as sliders, one live view's
scores redrawn as they move.

The callback is :func:`litebot.retrieval.retrieve` with the :class:`RetrievalOptions` the
controls spell, so what the panel shows is what the robot would choose; the bars come from
:func:`litebot.viz.retrieval.draw_scores`. Nothing here displays anything.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Dict, Optional

import numpy as np

from ..viz import bare_figure, figure_png as _render
from ._panel import wire

#: the options the panel turns: name -> (min, max, step)
SLIDERS = {"near_m": (0.02, 0.40, 0.01), "appearance_power": (0.1, 2.0, 0.05),
           "rerank_weight": (0.0, 1.0, 0.05)}


@dataclass
class RetrievalPanelState:
    """What the panel shows now; updated in place whenever a control moves.

    Attributes
    ----------
    view : str
        The live view's label.
    options : litebot.retrieval.RetrievalOptions
        The options the ranking was made with.
    ranking : litebot.retrieval.Ranking
    png : bytes
        The score bars, as drawn into the panel's image.
    """

    view: str
    options: object
    ranking: object
    png: bytes


def _rerank_readout(ranking, names, options) -> str:
    """Which of the ``top_k`` best shortlisted were re-ranked, and which the same-blob rule left
    out (they stand on another live blob than the leader's): what ``top_k`` changes even where
    no score moves."""
    if not options.rerank:
        return ""
    short = np.asarray(ranking.detail.get("shortlist", []), float)
    top = [names[i] for i in np.argsort(-short, kind="stable")[:int(options.top_k)]]
    ranked = {names[i] for i in (ranking.detail.get("gms") or {})}
    left = [n for n in top if n not in ranked]
    return (f"<br>top {len(top)} of the shortlist: re-ranked {', '.join(sorted(ranked)) or 'none'}"
            + (f"; left out, on another blob: {', '.join(left)}" if left else ""))


def retrieval_panel(corpus, views: Dict[str, object], truth: Optional[Dict[str, str]] = None,
                    options=None, view: Optional[str] = None):
    """A live view to pick and the classical retrieval's options as controls; shows every
    demonstration's score, split into the shortlist's share and the ORB + GMS re-rank's.

    Parameters
    ----------
    corpus : litebot.demo.Corpus
        The demonstrations (their descriptors cached: :func:`litebot.retrieval.ensure_embeddings`).
    views : dict of str -> litebot.robot.Observation
        Live captures by label.
    truth : dict of str -> str, optional
        The right demonstration of each view, to colour the winner's box.
    options : litebot.retrieval.RetrievalOptions, optional
        Where the controls start (the defaults when None).
    view : str, optional
        The view shown first (the first of ``views`` when None).

    Returns
    -------
    ipywidgets.VBox
        With ``.controls`` (dict of widgets: ``view``, ``near_m``, ``appearance_power``,
        ``rerank``, ``rerank_weight``, ``top_k``) and ``.state`` (:class:`RetrievalPanelState`).
        ``rerank_weight`` and ``top_k`` are disabled while ``rerank`` is unticked.
    """
    import ipywidgets as w

    from ..retrieval import RetrievalOptions, retrieve
    from ..viz.retrieval import draw_scores

    options = options or RetrievalOptions()
    names = list(corpus.names)
    truth = truth or {}
    controls = {"view": w.Dropdown(options=list(views), value=view or next(iter(views)),
                                   description="live view")}
    for name, (lo, hi, step) in SLIDERS.items():
        controls[name] = w.FloatSlider(value=getattr(options, name), min=lo, max=hi, step=step,
                                       description=name, continuous_update=False)
    controls["rerank"] = w.Checkbox(value=options.rerank, description="re-rank by ORB + GMS")
    controls["top_k"] = w.IntSlider(value=options.top_k, min=1, max=len(names),
                                    description="top_k", continuous_update=False)
    for c in controls.values():
        c.style.description_width = "initial"
    text, image = w.HTML(), w.Image(format="png")
    state = RetrievalPanelState("", options, None, b"")

    def update(_=None):
        c = {k: v.value for k, v in controls.items()}
        controls["rerank_weight"].disabled = controls["top_k"].disabled = not c["rerank"]
        opts = replace(options, near_m=c["near_m"], appearance_power=c["appearance_power"],
                       rerank=c["rerank"], rerank_weight=c["rerank_weight"], top_k=c["top_k"])
        ranking = retrieve(corpus, views[c["view"]], "classical", opts)
        fig, ax = bare_figure((5.0, 0.6 + 0.35 * len(names)), 1)
        draw_scores(ax, ranking, names, opts.rerank_weight if opts.rerank else 0.0,
                    truth.get(c["view"]))
        fig.tight_layout()
        state.view, state.options, state.ranking = c["view"], opts, ranking
        state.png = _render(fig, dpi=72)
        image.value = state.png
        right = truth.get(c["view"])
        verdict = "" if right is None else (" (right)" if ranking.best == right
                                            else f" (wrong: the task is {right})")
        text.value = (f"<b>{ranking.best}</b> {ranking.best_score:.2f}{verdict}"
                      + _rerank_readout(ranking, names, opts)
                      + (f"<br><i>{ranking.message}</i>" if ranking.message else ""))

    box = w.VBox([controls["view"],
                  w.HBox([controls["near_m"], controls["appearance_power"]]),
                  w.HBox([controls["rerank"], controls["rerank_weight"], controls["top_k"]]),
                  text, image])
    return wire(controls, update, box, controls=controls, state=state)
