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
