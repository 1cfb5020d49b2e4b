"""LiteBot end to end: presets, bad input, and one full default run checked by the simulator."""

import json
from dataclasses import replace

import numpy as np
import pytest

from litebot.bot import (PRESETS, Config, ConfigError, CorpusError, CorpusMismatchWarning, LiteBot,
                         preset)
from litebot.demo import load_corpus


@pytest.fixture(scope="module")
def corpus():
    return load_corpus("data/demos")


def test_presets():
    assert set(PRESETS) == {"thesis", "default"}
    t, d = preset("thesis"), preset("default")
    assert (t.image_size, t.renderer, t.transfer, t.align.loop, t.align.threshold_mm) == (
        1024, "tiny", "paper", "thesis", 200.0)
    assert t.estimate.features["nfeatures"] == 10000 and t.estimate.use_outlier_filter
    assert t.estimate.gms["implementation"] == "opencv"  # the thesis's matchGMS; ours is the same
    assert t.retrieval in ("dino", "fixed")
    assert (d.image_size, d.renderer, d.transfer, d.align.loop, d.retrieval) == (
        512, "auto", "rigid", "closed", "classical")
    # only the sim-only segmentation filter reads the simulator's label maps
    assert not d.needs_segmentation and not t.needs_segmentation
    assert d.replace(estimate=replace(d.estimate, segmentation="sim")).needs_segmentation
    with pytest.raises(ConfigError, match="choose one of"):
        preset("fastest")
    with pytest.raises(ConfigError):
        Config(transfer="affine")


def test_bad_corpora(corpus):
    with pytest.raises(CorpusError, match="no demonstrations"):
        LiteBot([], Config())
    with pytest.raises(CorpusError, match="image size"):
        LiteBot(corpus, Config(image_size=1024))
    with pytest.warns(CorpusMismatchWarning):
        LiteBot(corpus, Config(image_size=1024, on_mismatch="warn"))
    with pytest.raises(ConfigError, match="fixed_demo"):
        LiteBot(corpus, Config(retrieval="fixed")).choose(None)


def test_full_default_run_succeeds(corpus):
    from litebot.scenes import DEFAULT_TRIAL
    from litebot.sim import World
    from litebot.sim.tasks import check

    bot = LiteBot(corpus, preset("default"))
    with World.from_trial(DEFAULT_TRIAL, image_size=512) as world:
        result = bot.run(world)
        outcome = check(world, DEFAULT_TRIAL.task)
    assert result.status == "executed", result.message
    assert result.demo == "mug" and result.ranking.best == "mug"
    assert result.align.converged and result.align.iterations[-1].error_mm < 2.0
    assert outcome.success, outcome.message
    data = json.loads(json.dumps(result.to_json()))
    assert data["demo"] == "mug" and data["status"] == "executed"
    assert len(data["trajectory"]) == len(corpus["mug"].keyframes)
    assert data["timings"]["align_seconds"] > 0 and data["align"]["iterations"][0]["counts"]
    np.testing.assert_allclose(data["offset"], result.offset, atol=1e-6)


def test_empty_table_is_reported_not_raised(corpus):
    from litebot.align import AlignConfig
    from litebot.scenes import parse_trial
    from litebot.sim import World

    trial = parse_trial({"id": "empty", "task": "mug", "objects": [
        {"name": "mug", "position": [0.5, 0.6, 0.45], "euler": [0, 0, 0]}]})
    cfg = preset("default").replace(image_size=256, on_mismatch="warn",
                                    align=AlignConfig(move_steps=20))
    with pytest.warns(CorpusMismatchWarning):
        bot = LiteBot(corpus, cfg)
    with World.from_trial(trial, image_size=256) as world:
        result = bot.run(world, demo="mug")
    assert result.status == "align_failed" and not result
    assert "search poses" in result.message
    json.dumps(result.to_json())


def test_domino_line_of_table_4_1_topples(corpus):
    """The line of identical dominoes is a repeating pattern: a fit slid by one domino (4 cm)
    looks as good to ICP and to a one-sided view error, and then the push starts behind the
    second domino. The free-space check must keep the first domino where it is."""
    from litebot.scenes import load_suite
    from litebot.sim import World
    from litebot.sim.tasks import check

    trial = load_suite("data/suites/thesis.json")["domino-1"]
    bot = LiteBot(corpus, preset("default"))
    with World.from_trial(trial, image_size=512) as world:
        result = bot.run(world)
        outcome = check(world, trial.task)
    assert result.status == "executed", result.message
    assert result.demo == "domino" and result.align.converged, result.align.reason
    assert outcome.success, outcome.message
