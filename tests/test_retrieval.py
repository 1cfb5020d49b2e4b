"""Demonstration retrieval (thesis 3.4, 5.3, 5.4): :func:`litebot.retrieval.retrieve`.

The live scenes are Table 4.1's live poses, captured from the demonstration's start pose and from
one common look pose above the table; sim captures are made once per module.
"""

import shutil
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from litebot.demo import load_corpus
from litebot.retrieval import (RetrievalError, RetrievalWarning, ensure_embeddings, retrieve,
                               stack_entries, shortlist_scores, describe_blobs, VERSIONS)

DEMOS = Path(__file__).resolve().parents[1] / "data" / "demos"
NAMES = ("lego", "mug", "ball", "jenga", "domino")


@pytest.fixture(scope="module")
def corpus_dir(tmp_path_factory):
    """A copy of the thesis's five of data/demos (the tests below are about them), so that cached
    embeddings never land in the repository."""
    out = tmp_path_factory.mktemp("corpus") / "demos"
    for name in NAMES:
        shutil.copytree(DEMOS / name, out / name, ignore=shutil.ignore_patterns("embeddings"))
    return out


@pytest.fixture(scope="module")
def all_demos(tmp_path_factory):
    """A copy of all of data/demos: the five and the two-object ones (thesis 5.1)."""
    out = tmp_path_factory.mktemp("all") / "demos"
    shutil.copytree(DEMOS, out, ignore=shutil.ignore_patterns("embeddings"))
    return load_corpus(out)


@pytest.fixture(scope="module")
def corpus(corpus_dir):
    return load_corpus(corpus_dir)


@pytest.fixture(scope="module")
def lives(corpus):
    from litebot.scenes import DEFAULT_TRIAL
    from litebot.sim.groundtruth import table_trial
    from litebot.sim.world import World, start_pose

    look = start_pose((0.5, 0.02), height=0.65)
    out = {}
    for name in NAMES:
        with World.from_trial(table_trial(name, "live"), image_size=512) as world:
            for pose, X in (("demo", corpus[name].context.X_WE), ("look", look)):
                world.move_to(X, teleport=True)
                out[name, pose] = world.capture()
    with World.from_trial(DEFAULT_TRIAL, image_size=512) as world:  # a mug with a lego beside it
        world.move_to(look, teleport=True)
        out["mug+lego", "look"] = world.capture()
    return out


@pytest.mark.parametrize("pose", ["demo", "look"])
@pytest.mark.parametrize("name", NAMES)
def test_classical_picks_the_table_4_1_demo(corpus, lives, name, pose):
    r = retrieve(corpus, lives[name, pose])
    assert r.best == name, f"{name} from the {pose} pose: {list(zip(r.names, r.scores.round(2)))}"
    assert r.method == "classical" and len(r) == len(NAMES)
    assert np.all(np.diff(r.scores) <= 0)


@pytest.mark.parametrize("pose", ["demo", "look"])
@pytest.mark.parametrize("name", NAMES)
def test_the_two_object_demonstrations_do_not_take_the_table_4_1_scenes(all_demos, lives, name, pose):
    """lego_tray, ball_tray and lego_jenga begin with a lego or a ball, 27-28 cm from where the
    single-object demonstrations have them, and the look scores them on any of their objects
    (the jenga block of lego_jenga): Table 4.1's live scenes keep their own demonstration among
    the leaders LiteBot looks at again (litebot.bot.leaders: the first two, and the best single
    task's when one of them has several stages), where the second looks decide."""
    assert len(all_demos) == 8
    r = retrieve(all_demos, lives[name, pose])
    stages = {d.name: len(d.stages) for d in all_demos}
    leaders, rest = list(r.names[:2]), list(r.names[2:])
    if any(stages[n] > 1 for n in leaders):
        leaders += [n for n in rest if stages[n] == 1][:1]
    assert name in leaders, f"{name} from the {pose} pose: {list(zip(r.names, r.scores.round(2)))}"
    if stages[r.best] == 1:
        assert r.best == name


def test_distractor_beside_the_mug(corpus, lives):
    r = retrieve(corpus, lives["mug+lego", "look"])
    assert r.best == "mug"
    assert r.names[1] == "lego"  # the distractor's demonstration is the runner-up
    assert len(r.detail["live_blobs"]) == 2


def test_corpus_as_folder_or_list(corpus_dir, corpus, lives):
    obs = lives["ball", "look"]
    assert retrieve(corpus_dir, obs).best == "ball"
    assert retrieve(list(corpus.demos), obs).best == "ball"


def test_empty_corpus_refused(lives, tmp_path):
    with pytest.raises(RetrievalError, match="no demonstrations"):
        retrieve([], lives["mug", "look"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(RetrievalError):
            retrieve(tmp_path, lives["mug", "look"])


def test_mixed_renderers_refused(corpus, lives):
    demos = list(corpus.demos)
    demos[0] = replace(demos[0], meta=replace(demos[0].meta, renderer="tiny"))
    with pytest.raises(RetrievalError, match="mixes renderers"):
        retrieve(demos, lives["mug", "look"])


def test_live_renderer_differs_warns(corpus, lives):
    obs = replace(lives["mug", "look"], renderer="tiny")
    with pytest.warns(RetrievalWarning, match="renderer"):
        retrieve(corpus, obs)


def test_missing_demo_gives_best_candidate_with_low_score(corpus, lives):
    without = [d for d in corpus.demos if d.name != "domino"]
    r = retrieve(without, lives["domino", "look"])
    assert r.best in {d.name for d in without}
    assert r.best_score < 0.2 and "lack" in r.message
    assert retrieve(corpus, lives["domino", "look"]).message == ""


def test_nothing_in_view(corpus, lives):
    obs = lives["mug", "look"]
    table_only = replace(obs, depth=np.full_like(obs.depth, np.median(obs.depth)))
    r = retrieve(corpus, table_only)
    assert "nothing stands" in r.message and r.best_score == 0.0


def test_embeddings_cached_and_recomputed_when_stale(corpus_dir, lives):
    c = load_corpus(corpus_dir)
    first = ensure_embeddings(c, "classical")
    paths = [Path(p) for p in first["paths"]]
    assert len(paths) == 5 and all(p.is_file() for p in paths)
    assert all(p.parent.name == "embeddings" and p.name == f"classical-v{VERSIONS['classical']}.npz" for p in paths)
    assert ensure_embeddings(c, "classical")["computed"] == 0
    r = retrieve(c, lives["lego", "look"])
    assert r.detail["cache"] == {"read": 5, "computed": 0}
    # a re-recorded context (another hash) makes its cached descriptors stale
    demos = list(c.demos)
    i = [d.name for d in demos].index("lego")
    ctx = demos[i].context
    rgb = ctx.rgb.copy()
    rgb[0, 0] ^= 1
    stale = replace(c, demos=tuple(replace(d, context=replace(ctx, rgb=rgb)) if j == i else d
                                   for j, d in enumerate(demos)))
    assert ensure_embeddings(stale, "classical")["computed"] == 1


def test_shortlist_over_1000_is_fast(corpus):
    entries = [describe_blobs(d.context) for d in corpus.demos]
    colour = np.concatenate([np.repeat(e.colour, 200, 0) for e in entries])
    shape = np.concatenate([np.repeat(e.shape, 200, 0) for e in entries])
    owner = np.arange(len(colour))
    live = entries[1]
    # its time over 1,000 demonstrations is measured by benchmarks/retrieval.py
    s = shortlist_scores(live, colour, shape, owner, len(colour))
    assert s.shape == (1000,) and np.argmax(s) // 200 == 1


def test_where_objects_stand_breaks_a_tie_between_two_known_objects():
    """Two known objects in view: the one standing near where its demonstration was is the task's."""
    colour = np.eye(2)  # two blobs alike in everything but where they stand
    shape = np.zeros((2, 9))
    shape[:, 7:9] = [[0.4, -0.1], [0.6, 0.0]]  # where each demonstration's object stood
    from litebot.retrieval import BlobDescriptor
    live_shape = np.zeros((2, 9))
    live_shape[:, 7:9] = [[0.42, -0.12], [0.51, -0.15]]  # demo 0's object moved 3 cm; demo 1's 17 cm
    live = BlobDescriptor(np.eye(2), live_shape)
    near = shortlist_scores(live, colour, shape, np.array([0, 1]), 2)
    assert near[0] > 1.5 * near[1]
    blind = shortlist_scores(live, colour, shape, np.array([0, 1]), 2, near_m=None)
    np.testing.assert_allclose(blind[0], blind[1])


def test_a_line_of_parts_is_placed_by_its_part_nearest_the_demonstration():
    """A domino line seen whole has its centroid 15 cm from the demonstration's close view of
    its first dominoes although the first one has not moved; a one-part blob is placed by its
    centroid."""
    from litebot.retrieval import BlobDescriptor, _proximity

    demo_shape = np.zeros((1, 9))
    demo_shape[0, 7:9] = [0.52, 0.0]
    live_shape = np.zeros((2, 9))
    live_shape[:, 7:9] = [[0.67, 0.0], [0.67, 0.0]]
    live_shape[0, 3] = np.log(10)  # ten parts
    footprint = np.c_[np.linspace(0.5, 0.85, 50), np.zeros(50)]
    live = BlobDescriptor(np.zeros((2, 4)), live_shape, nearest=(footprint, footprint))
    prox = _proximity(live.shape, demo_shape, 0.12, live.nearest)
    assert prox[0, 0] > 0.99 and prox[1, 0] < 0.4


def test_a_domino_line_among_two_distractors_is_the_task(corpus):
    """A domino line moved 5 cm (its first domino) between a mug and a jenga block that each
    stand 13-14 cm from their own demonstrations' places (a scene of our own): the mug looks
    more like its demonstration than the line seen whole looks like its close-up, and with the
    similarity as it is and an 18 cm proximity it won; the task meant is the line."""
    from litebot import LiteBot, preset
    from litebot.scenes import parse_trial
    from litebot.sim import World

    trial = parse_trial({"id": "domino-among", "task": "domino", "objects": [
        {"name": "domino", "position": [0.47, -0.04, 0.455], "euler": [0, 0, -1.0]}],
        "distractors": [{"name": "mug", "position": [0.63, 0.01, 0.45]},
                        {"name": "jenga", "position": [0.40, -0.23, 0.45], "euler": [0, 0, 0.5]}]})
    with World.from_trial(trial, image_size=512, segmentation=False) as world:
        world.move_to(LiteBot(corpus, preset("default")).look_pose())
        live = world.capture()
    assert retrieve(corpus, live).best == "domino"
    assert retrieve(corpus, live, near_m=0.18, appearance_power=1.0).best == "mug"


def test_gms_does_not_let_a_textured_distractor_outvote_the_object_meant(corpus):
    """A jenga block 7 cm from its demonstration's place and a lego 13 cm from its own (a scene
    of our own, in no suite): the shortlist prefers the jenga, where it stands; ORB + GMS find
    20 matches on the lego and none on the plain block seen from afar. Re-ranking every
    shortlisted demonstration chose the lego; re-ranking only those whose best blob is the
    leader's keeps the jenga."""
    from litebot import LiteBot, preset
    from litebot.scenes import parse_trial
    from litebot.sim import World

    spec = {"id": "jenga-rerank", "task": "jenga",
            "objects": [{"name": "jenga", "position": [0.34, -0.14, 0.45], "euler": [0, 0, 0.6]}],
            "distractors": [{"name": "lego", "position": [0.52, -0.10, 0.45], "euler": [0, 0, 0.3]}]}
    with World.from_trial(parse_trial(spec), image_size=512) as world:
        world.move_to(LiteBot(corpus, preset("default")).look_pose())
        live = world.capture()
    order = list(corpus.names)
    every = retrieve(corpus, live, rerank_same_blob=False)
    assert every.names[0] == "lego" and every.detail["gms"][order.index("lego")] > 0, every.names
    same = retrieve(corpus, live)
    assert same.names[0] == "jenga", (same.names, same.detail["gms"])
    # the shortlist itself is the same: only the re-rank differs
    assert np.allclose(every.detail["shortlist"], same.detail["shortlist"])


def test_second_looks_rank_the_leaders_again_and_keep_the_rest_below(corpus, lives):
    """:func:`confirm` puts the demonstrations looked at first, by their second-look scores, and
    the others after in their first order; it refuses names the corpus lacks and rankings of
    another method, naming them."""
    from litebot.retrieval import Ranking, confirm

    first = retrieve(corpus, lives["mug", "look"])
    # Table 4.1's mug moved 5 cm along y: the first look says how far, from blob to blob
    np.testing.assert_allclose(first.detail["shift"]["mug"], [0.0, 0.05], atol=0.01)
    # the mug and the lego seen again, each from its own start pose: the mug's view has a mug
    views = {"mug": lives["mug", "demo"], "lego": lives["mug", "look"]}
    again = confirm(corpus, first, views)
    assert again.names[:2] == ("mug", "lego") and set(again.detail["confirm"]) == {"mug", "lego"}
    assert list(again.names[2:]) == [n for n in first.names if n not in views]
    assert np.all(np.diff(again.scores) <= 0) and again.scores[1] > again.scores[2]
    assert again.detail["first_look"] == dict(zip(first.names, map(float, first.scores)))
    with pytest.raises(RetrievalError, match=r"no demonstrations named \['teapot'\]"):
        confirm(corpus, first, {"teapot": lives["mug", "demo"]})
    with pytest.raises(RetrievalError, match="not 'dino'"):
        confirm(corpus, Ranking("dino", first.names, first.scores, {}), views)


def test_second_looks_find_the_jenga_block_beside_a_duck():
    """A jenga block moved 7 cm with a rubber duck touching it in the look image (a scene of
    our own, in no suite): from the look, the two are one blob that scores as the mug. From
    near the jenga's and the mug's own start poses (each moved by how far the first look saw
    its object moved) the block's print matches the jenga's context, and the second looks
    choose it. The first look's leader is visited last: the arm ends at the mug's second-look
    pose (the run then moves on to the jenga's start pose)."""
    from litebot import LiteBot, preset
    from litebot.scenes import parse_trial
    from litebot.sim import World

    corpus = load_corpus(DEMOS)
    spec = {"id": "jenga-duck", "task": "jenga",
            "objects": [{"name": "jenga", "position": [0.36, -0.05, 0.45], "euler": [0, 0, 2.3]}],
            "clutter": [{"name": "duck", "position": [0.465, -0.085, 0.46], "euler": [0, 0, -1.0]}]}
    bot = LiteBot(corpus, preset("default"))
    with World.from_trial(parse_trial(spec), image_size=512, arm_visuals=False) as world:
        world.move_to(bot.look_pose())
        first = bot.choose(world.capture())
        again = bot.confirm(world, first)
        X_end = world.ee_pose()
    # (lego_jenga, on its jenga block, may come between: litebot.bot.leaders keeps the jenga's)
    assert first.best == "mug" and "jenga" in first.names[1:3], first.names
    assert again.best == "jenga" and again.detail["confirm"]["jenga"] > 2 * again.detail["confirm"]["mug"]
    X_mug = bot.second_look_pose("mug", first.detail["shift"]["mug"])
    np.testing.assert_allclose(X_end[:3, 3], X_mug[:3, 3], atol=0.002)


def test_options_object_and_keywords_agree(corpus, lives):
    """:class:`RetrievalOptions` (issue 14): keywords build one; both give the same ranking."""
    from litebot.retrieval import RetrievalError, RetrievalOptions

    live = lives["mug+lego", "look"]
    by_keywords = retrieve(corpus, live, near_m=0.18, top_k=2)
    by_object = retrieve(corpus, live, "classical", RetrievalOptions(near_m=0.18, top_k=2))
    assert by_keywords.names == by_object.names
    assert np.array_equal(by_keywords.scores, by_object.scores)
    assert RetrievalOptions().blob_options() == {}
    with pytest.raises(RetrievalError, match="unknown retrieval options"):
        retrieve(corpus, live, near=0.18)
