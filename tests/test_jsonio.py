"""The one JSON converter (:mod:`litebot.jsonio`, issue 14): each of its three callers gets what
its own converter gave before (the three are copied below from before the merge, verbatim)."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, is_dataclass

import numpy as np
import pytest

from litebot import bot, demo, evaluate
from litebot.jsonio import NotJsonableError, to_jsonable


# -- the three converters as they were (git show 5e21699:litebot/<module>.py) ------------------

def old_bot(value):
    if isinstance(value, dict):
        return {str(k): old_bot(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [old_bot(v) for v in value]
    if isinstance(value, np.ndarray):
        return np.round(value.astype(float), 6).tolist()
    if isinstance(value, (np.floating, float)):
        return None if not np.isfinite(value) else float(value)
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    return value


def old_evaluate(value):
    if is_dataclass(value) and not isinstance(value, type):
        return old_evaluate(asdict(value))
    if isinstance(value, dict):
        return {str(k): old_evaluate(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [old_evaluate(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def old_demo(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"cannot store {type(value).__name__} in demo.json; use numbers, strings, lists, dicts")


# -- an awkward value ---------------------------------------------------------------------------

@dataclass
class Inner:
    x: np.ndarray = field(default_factory=lambda: np.array([1, 2, 3]))
    y: float = float("nan")


@dataclass
class Outer:
    inner: Inner = field(default_factory=Inner)
    pair: tuple = (np.float32(0.1), np.int64(7))


def awkward(with_dataclass=True):
    value = {
        "nan": float("nan"), "inf": float("inf"), "np_nan": np.float64("nan"), "np_inf": np.float32("-inf"),
        "f32": np.float32(1 / 3), "f64": np.float64(2 / 3), "i": np.int32(-4), "b": np.bool_(True),
        "py": [1, 2.5, True, None, "s"], "tuple": (1, (np.float16(0.5), "t")),
        "ints": np.arange(4), "bools": np.array([True, False]), "floats": np.array([[1 / 3, np.nan], [np.inf, -0.0]]),
        "scalar_array": np.array(1.23456789), 3: {"4": (5,), 6: np.uint8(255)},
    }
    if with_dataclass:
        value["dataclass"] = Outer()
        value["dataclasses"] = [Inner(), (Outer(),)]
    return value


def same(a, b):
    """Equal, NaN equal to NaN, and of the same types all the way down (repr shows both)."""
    return repr(a) == repr(b)


def test_bot_caller_gets_what_it_got():
    value = awkward()
    assert same(bot._jsonable(value), old_bot(value))
    assert same(to_jsonable(value, nonfinite=None, digits=6, dataclasses=False), old_bot(value))


def test_evaluate_caller_gets_what_it_got():
    value = awkward()
    assert same(to_jsonable(value), old_evaluate(value))
    assert same(evaluate.config_json(value), old_evaluate(value))


@pytest.mark.parametrize("allow_nan", [True, False])
def test_demo_caller_writes_what_it_wrote(allow_nan):
    value = awkward(with_dataclass=False)
    try:
        want = json.dumps(value, allow_nan=allow_nan, default=old_demo)
    except ValueError as e:
        with pytest.raises(ValueError, match=str(e)):
            json.dumps(value, allow_nan=allow_nan, default=demo._jsonable)
    else:
        assert json.dumps(value, allow_nan=allow_nan, default=demo._jsonable) == want
    finite = {k: v for k, v in value.items() if k not in ("nan", "inf", "np_nan", "np_inf", "floats")}
    assert (json.dumps(finite, allow_nan=False, default=demo._jsonable)
            == json.dumps(finite, allow_nan=False, default=old_demo))


@pytest.mark.parametrize("bad", [Inner(), {1, 2}, object()])
def test_demo_refuses_what_it_refused(bad):
    with pytest.raises(TypeError) as old:
        json.dumps({"k": bad}, default=old_demo)
    with pytest.raises(TypeError) as new:
        json.dumps({"k": bad}, default=demo._jsonable)
    assert str(new.value) == str(old.value)


def test_strict_names_the_type():
    with pytest.raises(NotJsonableError, match="cannot store set"):
        to_jsonable({"k": {1}}, strict=True)
    assert to_jsonable({"k": {1}}) == {"k": {1}}
