"""The retrieval panel of notebook 08, driven headless: its controls are the RetrievalOptions of
the ranking it draws, and the bars add up to the ranking's scores."""

import shutil

import numpy as np
import pytest

from litebot.demo import load_corpus
from litebot.retrieval import RetrievalOptions, retrieve
from litebot.tutorial import data_dir
from litebot.viz.retrieval import score_parts
from litebot.widgets import retrieval_panel

FIVE = ("lego", "mug", "ball", "jenga", "domino")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """The thesis's five demonstrations, copied so that their cached descriptors stay here."""
    root = tmp_path_factory.mktemp("demos")
    for name in FIVE:
        shutil.copytree(data_dir("demos", name), root / name,
                        ignore=shutil.ignore_patterns("embeddings"))
    return load_corpus(root)


def test_the_bars_split_each_score_into_shortlist_and_rerank(corpus):
    live = corpus["mug"].context
    for opts in (RetrievalOptions(), RetrievalOptions(rerank_weight=0.6, top_k=5),
                 RetrievalOptions(rerank=False)):
        r = retrieve(corpus, live, options=opts)
        short, rerank, n = score_parts(r, list(corpus.names), opts.rerank_weight)
        assert np.allclose(short + rerank, [r.score_of(x) for x in corpus.names])
        assert ((n >= 0).sum() == 0) == (not opts.rerank)
        assert np.all(rerank[n < 0] == 0)


def test_the_panel_ranks_with_the_options_its_controls_spell(corpus):
    views = {f"{n} context": corpus[n].context for n in ("mug", "lego")}
    truth = {f"{n} context": n for n in ("mug", "lego")}
    panel = retrieval_panel(corpus, views, truth)
    c, state = panel.controls, panel.state
    assert state.ranking.best == "mug" and state.options == RetrievalOptions()
    assert state.png[:4] == b"\x89PNG" and "right" in panel.children[3].value
    first = state.ranking.score_of("mug")
    c["rerank_weight"].value = 0.8
    assert state.options.rerank_weight == 0.8 and state.ranking.score_of("mug") != first
    c["near_m"].value = 0.05
    assert state.options.near_m == 0.05
    c["rerank"].value = False
    assert c["rerank_weight"].disabled and c["top_k"].disabled and not state.ranking.detail["gms"]
    c["rerank"].value = True
    assert not c["rerank_weight"].disabled
    png = state.png
    c["view"].value = "lego context"
    assert state.view == "lego context" and state.ranking.best == "lego" and state.png != png


def test_top_k_shows_what_it_changes_even_where_no_score_moves(corpus):
    views = {"mug context": corpus["mug"].context}
    panel = retrieval_panel(corpus, views)
    c, text = panel.controls, panel.children[3]
    c["top_k"].value = 1
    one = text.value
    assert "top 1 of the shortlist" in one
    c["top_k"].value = 5
    ranked = set(panel.state.ranking.detail["gms"])
    assert "top 5 of the shortlist" in text.value and text.value != one
    # every one of the five is either re-ranked or named as left out by the same-blob rule
    names = list(corpus.names)
    left = text.value.split("left out, on another blob: ")[-1] if "left out" in text.value else ""
    assert len(ranked) + len([n for n in names if n in left]) == 5
