import json

import pytest

from litebot.scenes import DEFAULT_TRIAL, SceneError, load_suite, parse_suite, parse_trial, trial_from_json

GOOD = {"id": "mug-1", "task": "mug",
        "objects": [{"name": "mug", "position": [0.5, 0.0, 0.45], "euler": [0, 0, -0.5236]}],
        "distractors": [{"name": "lego", "position": [0.62, 0.1, 0.45], "euler": [0, 0, 0]}]}


def test_parse_round_trip():
    trial = parse_trial(GOOD)
    assert trial.target.name == "mug" and trial.distractors[0].name == "lego"
    assert parse_trial(trial.to_json()) == trial
    assert DEFAULT_TRIAL == trial


def _with(path, value):
    data = json.loads(json.dumps(GOOD))
    node = data
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


@pytest.mark.parametrize("path,value,field", [
    (("id",), KeyError, "'id'"),
    (("task",), "cup", "'task'"),
    (("objects",), [], "'objects'"),
    (("objects", 0, "name"), "teapot", "'name'"),
    (("objects", 0, "position"), [0.5, 0.0], "'position'"),
    (("objects", 0, "position"), [0.5, "x", 0.4], "'position'"),
    (("objects", 0, "euler"), [0, 0, float("nan")], "'euler'"),
    (("distractors", 0, "name"), "cat", "distractors[0]"),
    (("objects", 0, "colour"), "red", "unknown field"),
])
def test_malformed_trials_name_trial_and_field(path, value, field):
    with pytest.raises(SceneError) as e:
        parse_trial(_with(path, value))
    assert field in str(e.value)
    if path != ("id",):
        assert "mug-1" in str(e.value)


def test_task_object_must_be_present():
    data = _with(("objects", 0, "name"), "lego")
    with pytest.raises(SceneError, match="no 'mug'"):
        parse_trial(data)


def test_suite_checks(tmp_path):
    suite = parse_suite({"name": "s", "trials": [GOOD, dict(GOOD, id="mug-2")]})
    assert len(suite) == 2 and suite["mug-2"].id == "mug-2"
    with pytest.raises(SceneError, match="twice"):
        parse_suite({"name": "s", "trials": [GOOD, GOOD]})
    bad = tmp_path / "bad.json"
    bad.write_text('{"name": "s", "trials": [')
    with pytest.raises(SceneError, match="not valid JSON"):
        load_suite(bad)
    with pytest.raises(SceneError, match="trial #1"):
        parse_suite({"name": "s", "trials": [GOOD, {"task": "mug"}]})
    with pytest.raises(SceneError, match="no such suite"):
        load_suite(tmp_path / "missing.json")
    with pytest.raises(SceneError, match="not valid JSON"):
        trial_from_json("{")


# -- clutter and the scene generator -----------------------------------------------------------

import math  # noqa: E402

import numpy as np  # noqa: E402

from litebot.scenes import (APART_M, DISTRACTOR_OWN_M, DISTRACTOR_RATIO, MOVE_M,  # noqa: E402
                            GenerationError, generate_suite, is_clutter)


def test_clutter_names_and_field():
    assert is_clutter("duck") and is_clutter("random-042") and not is_clutter("random-42")
    assert not is_clutter("mug")
    data = dict(GOOD, clutter=[{"name": "random-007", "position": [0.4, 0.1, 0.46]}])
    trial = parse_trial(data)
    assert trial.clutter[0].name == "random-007" and parse_trial(trial.to_json()) == trial
    with pytest.raises(SceneError, match="clutter is one of"):
        parse_trial(dict(GOOD, clutter=[{"name": "lego", "position": [0.4, 0.1, 0.46]}]))
    with pytest.raises(SceneError, match="go in 'clutter'"):
        parse_trial(dict(GOOD, distractors=[{"name": "duck", "position": [0.4, 0.1, 0.46]}]))


def test_generator_is_deterministic_and_spreads_tasks():
    a = generate_suite(seed=11, trials=20, clutter=0.25)
    b = generate_suite(seed=11, trials=20, clutter=0.25)
    assert a.trials == b.trials
    assert a.trials != generate_suite(seed=12, trials=20, clutter=0.25).trials
    tasks = [t.task for t in a]
    assert all(tasks.count(k) == 4 for k in ("lego", "mug", "ball", "jenga", "domino"))
    assert sum(bool(t.distractors) for t in a) == round(20 / 3)
    assert sum(bool(t.clutter) for t in a) == 5
    assert len({t.id for t in a}) == 20


def test_generator_draws_within_the_rules():
    demos = {t.task: t.target for t in load_suite("data/suites/demos.json")}
    suite = generate_suite(seed=5, trials=60, distractors=0.5, clutter=0.3)
    for trial in suite:
        demo, obj = demos[trial.task], trial.target
        moved = math.dist(obj.position[:2], demo.position[:2])
        assert moved <= MOVE_M + 1e-3
        assert f"moved {100 * moved:.1f} cm" in trial.notes
        turn = (obj.euler[2] - demo.euler[2] + math.pi) % (2 * math.pi) - math.pi
        if trial.task != "ball":
            assert obj.euler[:2] == (0.0, 0.0) and abs(turn) <= math.pi / 2 + 1e-3
        for d in trial.distractors:
            own = math.dist(d.position[:2], demos[d.name].position[:2])
            assert own >= max(DISTRACTOR_OWN_M, DISTRACTOR_RATIO * moved) - 1e-3, trial.id
            assert d.name not in (trial.task, "domino")
        for d in trial.distractors + trial.clutter:
            if trial.task != "domino":
                assert math.dist(d.position[:2], obj.position[:2]) >= APART_M - 1e-3
    tips = [np.degrees(np.arccos(np.cos(t.target.euler[0]) * np.cos(t.target.euler[1])))
            for t in suite if t.task == "ball"]
    assert max(tips) <= 30.0 + 1e-6 and max(tips) > 5.0


def test_generator_rejects_until_the_check_passes():
    calls = []

    def check(trial):  # refuses every lego to the robot's left of the demonstration
        calls.append(trial.id)
        return trial.target.position[1] < 0.0

    suite = generate_suite(seed=2, trials=6, tasks=["lego"], check=check)
    assert all(t.target.position[1] < 0.0 for t in suite)
    assert len(calls) == sum(suite.meta["draws"]) > 6
    assert suite.trials == generate_suite(seed=2, trials=6, tasks=["lego"], check=check).trials


@pytest.mark.parametrize("kwargs,message", [
    (dict(tasks=["teapot"]), "unknown task"),
    (dict(distractors=1.5), "within \\[0, 1\\]"),
    (dict(clutter=-0.1), "within \\[0, 1\\]"),
    (dict(trials=0), "positive whole number"),
])
def test_generator_refuses_impossible_requests(kwargs, message):
    args = dict(seed=1, trials=3)
    args.update(kwargs)
    with pytest.raises(GenerationError, match=message):
        generate_suite(**args)


def test_generator_gives_up_with_a_named_error():
    with pytest.raises(GenerationError, match="no draw of 4 passed"):
        generate_suite(seed=1, trials=1, check=lambda t: False, max_attempts=4)


def test_suite_saves_and_loads(tmp_path):
    suite = generate_suite(seed=4, trials=5, clutter=0.4)
    again = load_suite(suite.save(tmp_path / "s.json"))
    assert again.trials == suite.trials and again.meta == suite.meta


# -- two-object tasks (thesis 5.1) -------------------------------------------------------------

from litebot.scenes import (HALF_SIZE_M, MULTISTAGE_TASKS, OBJECT_NAMES, PAIR_APART_M,  # noqa: E402
                            TABLE_X, TABLE_Y, TASK_NAMES, task_objects)


def test_two_object_tasks_name_their_objects_and_need_both():
    assert TASK_NAMES == OBJECT_NAMES + ("lego_tray", "ball_tray", "lego_jenga")
    assert task_objects("lego_jenga") == ("lego", "jenga") and task_objects("jenga") == ("jenga",)
    with pytest.raises(KeyError, match="known tasks"):
        task_objects("tray")  # an object things are put into, no task by itself
    data = {"id": "lego_tray-1", "task": "lego_tray",
            "objects": [{"name": "tray", "position": [0.5, 0.1, 0.45]},
                        {"name": "lego", "position": [0.5, -0.1, 0.45]}]}
    trial = parse_trial(data)
    assert trial.target.name == "lego" and [o.name for o in trial.targets] == ["lego", "tray"]
    with pytest.raises(SceneError, match="no 'tray'"):
        parse_trial(dict(data, objects=data["objects"][1:]))
    with pytest.raises(SceneError, match="'task'"):
        parse_trial(dict(data, task="tray"))


def test_the_default_tasks_stay_the_five_single_ones():
    """A seed's default suite is the one it drew before the two-object tasks came."""
    assert generate_suite(seed=1, trials=8).meta["generator"]["tasks"] == list(OBJECT_NAMES)


def test_a_two_object_trial_moves_both_objects_independently_and_keeps_them_apart():
    demos = {t.task: t for t in load_suite("data/suites/demos.json")}
    suite = generate_suite(seed=8, trials=30, tasks=list(MULTISTAGE_TASKS), distractors=0.5,
                           clutter=0.3)
    moves = []  # per trial, per object: (dx, dy) from its place in the demonstration's scene
    for trial in suite:
        assert [o.name for o in trial.objects] == list(task_objects(trial.task))
        for obj, demo in zip(trial.targets, demos[trial.task].targets):
            assert math.dist(obj.position[:2], demo.position[:2]) <= MOVE_M + 1e-3
            turn = (obj.euler[2] - demo.euler[2] + math.pi) % (2 * math.pi) - math.pi
            if obj.name != "ball":  # the ball is tipped too: its euler z is no turn
                assert obj.euler[:2] == (0.0, 0.0) and abs(turn) <= math.pi / 2 + 1e-3
            assert TABLE_X[0] <= obj.position[0] <= TABLE_X[1]
            assert TABLE_Y[0] <= obj.position[1] <= TABLE_Y[1]
        moves.append([np.subtract(o.position[:2], d.position[:2])
                      for o, d in zip(trial.targets, demos[trial.task].targets)])
        first, second = trial.targets
        assert math.dist(first.position[:2], second.position[:2]) >= PAIR_APART_M - 1e-3
        assert "they stand" in trial.notes
        for d in trial.distractors + trial.clutter:
            assert d.name not in task_objects(trial.task)
            assert math.dist(d.position[:2], first.position[:2]) >= APART_M - 1e-3
            assert (math.dist(d.position[:2], second.position[:2])
                    >= APART_M + HALF_SIZE_M.get(second.name, 0.0) - 1e-3), trial.id
    moves = np.array(moves)  # (trials, 2 objects, 2)
    assert sorted({t.task for t in suite}) == sorted(MULTISTAGE_TASKS)
    # each object's move differs between trials, and the two objects' from each other
    for k in (0, 1):
        assert len(np.unique(np.round(moves[:, k], 4), axis=0)) == len(suite)
    assert np.all(np.abs(moves[:, 0] - moves[:, 1]).max(axis=1) > 1e-3)
    for axis in (0, 1):  # drawn independently: the one's move says little of the other's
        assert abs(np.corrcoef(moves[:, 0, axis], moves[:, 1, axis])[0, 1]) < 0.5
    assert any(t.distractors for t in suite) and any(t.clutter for t in suite)
