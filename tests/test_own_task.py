"""Your own object and task (notebook 12, examples/your_own_task.py): registered, placed, checked,
drawn into suites, evaluated; and the shipped tasks untouched by it."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from litebot.scenes import (OBJECT_NAMES, TASK_NAMES, SceneError, generate_suite, load_plugins,
                            load_suite, parse_trial, task_names, task_objects)
from litebot.sim import World
from litebot.sim.objects import register_object, registered_object, urdf_path
from litebot.sim.tasks import check, check_pick, register_task, scripted_solution

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "examples" / "your_own_task.py"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _registries():
    import litebot.scenes as scenes
    import litebot.sim.objects as objects
    import litebot.sim.tasks as tasks
    return [scenes._USER_OBJECTS, scenes._USER_TASKS, scenes._USER_SCENES, scenes._LOADED_PLUGINS,
            objects._REGISTERED, tasks._REGISTERED]


@pytest.fixture(scope="module")
def duck():
    # The registries are the process's: restored afterwards, so that the duck does not follow
    # later test modules into worlds of their own processes, which were never told of it.
    saved = [r.copy() for r in _registries()]
    load_plugins([str(SCRIPT)])  # what --plugin and LITEBOT_PLUGINS do: it registers the duck
    yield next(m for name, m in sys.modules.items()
               if name.startswith("litebot_plugin_") and getattr(m, "NAME", None) == "toy_duck")
    for registry, before in zip(_registries(), saved):
        registry.clear()
        registry.update(before)


def _draw(suite):
    g = suite.meta["generator"]
    return generate_suite(g["seed"], g["trials"], tasks=g["tasks"], distractors=g["distractors"],
                          clutter=g["clutter"])


def test_the_shipped_suites_are_drawn_as_before(duck):
    assert task_names()[:len(TASK_NAMES)] == TASK_NAMES and "toy_duck" in task_names()
    # the committed suite's trials that passed the check at their first draw are the unchecked
    # draws; its clutter holds pybullet_data's duck, which must stay the shipped clutter duck
    committed = load_suite(ROOT / "data" / "suites" / "multistage.json")
    drawn = _draw(committed)
    firsts = [(a, b) for a, b, n in zip(committed.trials, drawn.trials, committed.meta["draws"]) if n == 1]
    assert len(firsts) > 80 and all(a == b for a, b in firsts)
    assert any(c.name == "duck" for t in drawn for c in t.clutter)
    assert [t.task for t in generate_suite(seed=3, trials=5)] == list(OBJECT_NAMES)
    assert urdf_path("duck") == "duck_vhacd.urdf" and registered_object("duck") is None


def test_shipped_names_are_refused():
    for name in ("lego", "tray", "duck", "teddy", "lego_tray"):
        with pytest.raises(SceneError, match="ships"):
            register_object(name, "duck_vhacd.urdf")
    with pytest.raises(SceneError, match="without '-'"):
        register_object("random-042", "duck_vhacd.urdf")
    with pytest.raises(SceneError, match="no URDF"):
        register_object("ghost", "no/such.urdf")
    with pytest.raises(SceneError, match="register them first"):
        register_task("ghost_pick", lambda world: True, objects=("ghost",))


def test_the_duck_stands_upright_and_its_scripted_pick_passes_its_check(duck):
    trial = parse_trial(duck.DEMO_SCENE)
    assert task_objects("toy_duck") == ("toy_duck",) and trial.target.name == "toy_duck"
    with World.from_trial(trial, image_size=64, renderer="tiny") as world:
        assert world.settle_report["toy_duck"]["on_table"]
        lo, hi = np.array(p.getAABB(world.objects["toy_duck"].body, -1, physicsClientId=world.client))
        assert 0.06 < hi[2] - lo[2] < 0.08 and hi[1] - lo[1] < 0.065  # upright, 5.5 cm across
        scripted_solution(world, "toy_duck")
        outcome = check(world, "toy_duck")
        assert outcome and outcome.task == "toy_duck" and outcome.details["lift_m"] >= duck.LIFT_M
        assert not check_pick(world, "toy_duck", lift_m=0.30)  # the check, not the pick, decides


def test_the_generator_draws_the_duck_with_shipped_distractors(duck):
    suite = generate_suite(seed=7, trials=3, tasks=["toy_duck"], distractors=1.0)
    assert [t.task for t in suite] == ["toy_duck"] * 3
    assert all(d.name in OBJECT_NAMES for t in suite for d in t.distractors)
    assert suite.trials == generate_suite(seed=7, trials=3, tasks=["toy_duck"], distractors=1.0).trials


def test_a_child_process_learns_the_task_from_litebot_plugins():
    code = ("from litebot.scenes import parse_trial, task_objects; "
            "t = parse_trial({'id': 'toy_duck-1', 'task': 'toy_duck', 'objects': "
            "[{'name': 'toy_duck', 'position': [0.5, 0, 0.45]}]}); print(task_objects(t.task))")
    out = subprocess.run([sys.executable, "-c", code], env={**ENV, "LITEBOT_PLUGINS": str(SCRIPT)},
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "('toy_duck',)" in out.stdout


def test_a_world_of_its_own_process_not_told_of_the_object_says_how_to_tell_it(duck, monkeypatch):
    """Registered here only (a notebook's cell, no plugin named): the simulator's process does
    not know the duck, and its error says how to teach it."""
    from litebot.scenes import parse_trial
    from litebot.sim.process import WorldProcess

    monkeypatch.delenv("LITEBOT_PLUGINS", raising=False)
    trial = parse_trial({"id": "toy_duck-1", "task": "toy_duck",
                         "objects": [{"name": "toy_duck", "position": [0.5, 0, 0.45]}]})
    with pytest.raises(KeyError, match="--plugin FILE"):
        WorldProcess.from_trial(trial, image_size=16, renderer="tiny")


def test_litebot_suite_names_a_missing_plugin(capsys, monkeypatch):
    from litebot import cli

    monkeypatch.delenv("LITEBOT_PLUGINS", raising=False)
    assert cli.main(["suite", "--plugin", "no_such_plugin.py", "--seed", "1", "--trials", "1",
                     "--out", "unused.json"]) == 2
    assert "no such file" in capsys.readouterr().err
    assert "LITEBOT_PLUGINS" not in os.environ  # children are not told of it


def test_the_script_records_draws_and_evaluates(tmp_path):
    out = subprocess.run([sys.executable, str(SCRIPT), "--out", str(tmp_path), "--trials", "1",
                          "--size", "256", "--renderer", "tiny"],
                         env=ENV, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "replayed: OK" in out.stdout and "Toy_duck" in out.stdout
    results = json.loads((tmp_path / "eval" / "results.json").read_text())
    trials = results["runs"][0]["trials"]
    assert [t["task"] for t in trials] == ["toy_duck"] and trials[0]["status"] != "crashed"
    assert load_suite(tmp_path / "suite.json").meta["checked"] is True
