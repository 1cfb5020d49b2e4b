"""The one converter of Python and numpy values into what :func:`json.dumps` takes.

The package writes JSON in three places, each with its own rule, kept here as parameters:

* results and configs of the evaluation (:mod:`litebot.evaluate`): dataclasses become dicts,
  arrays lists, NaN stays NaN (``results.json`` is written with ``allow_nan=True``);
  ``to_jsonable(value)``.
* a run's report (:meth:`litebot.bot.RunResult.to_json`): arrays as floats rounded to 6
  decimals, a non-finite scalar (NaN, inf) as ``None``, so that ``json.dumps`` writes strict
  JSON for the scalars; ``to_jsonable(value, nonfinite=None, digits=6, dataclasses=False)``.
* ``demo.json`` (:mod:`litebot.demo`): :func:`json.dumps`'s ``default`` hook, which refuses what
  is not numbers, strings, lists or dicts; ``to_jsonable(value, dataclasses=False, strict=True)``.
"""

from __future__ import annotations

import dataclasses as _dc

import numpy as np

#: ``nonfinite=KEEP`` leaves NaN and inf scalars as they are.
KEEP = "keep"


class NotJsonableError(TypeError):
    """A value of a type JSON cannot hold, under ``strict=True``."""


def to_jsonable(value, *, nonfinite=KEEP, digits=None, dataclasses: bool = True,
                strict: bool = False):
    """``value`` with its dataclasses, tuples, numpy arrays and numpy scalars made JSON's own.

    Parameters
    ----------
    value : object
        Anything; dicts, lists and tuples are converted recursively, dict keys with ``str``.
    nonfinite : object, optional
        What a non-finite scalar (Python or numpy float: NaN, inf) becomes: :data:`KEEP` (the
        default) leaves it, anything else (``None``) replaces it. Entries of arrays are not
        scalars here: they keep their NaN and inf.
    digits : int, optional
        Round array entries to this many decimals, after converting the array to float (an
        int array then becomes a list of floats). Scalars are never rounded.
    dataclasses : bool
        Convert dataclass instances with :func:`dataclasses.asdict`; False treats them as any
        other unknown type.
    strict : bool
        Raise :class:`NotJsonableError` for a value of an unknown type (not a number, string,
        bool, None, list, tuple, dict, dataclass or numpy value) instead of returning it as is.

    Returns
    -------
    object
        Made of dicts with str keys, lists, Python numbers, bools, strings and None (and, with
        ``strict=False``, the unknown values passed through).

    Raises
    ------
    NotJsonableError
        ``strict=True`` and a value JSON cannot hold.

    Examples
    --------
    >>> import numpy as np
    >>> to_jsonable({1: (np.float32(0.5), np.array([1, 2]))})
    {'1': [0.5, [1, 2]]}
    >>> to_jsonable([float("nan"), np.array([1 / 3])], nonfinite=None, digits=6)
    [None, [0.333333]]
    """
    def again(v):
        return to_jsonable(v, nonfinite=nonfinite, digits=digits, dataclasses=dataclasses,
                           strict=strict)

    if dataclasses and _dc.is_dataclass(value) and not isinstance(value, type):
        return again(_dc.asdict(value))
    if isinstance(value, dict):
        return {str(k): again(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [again(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist() if digits is None else np.round(value.astype(float), digits).tolist()
    if isinstance(value, (np.floating, float)):
        if nonfinite is not KEEP and not np.isfinite(value):
            return nonfinite
        return float(value) if isinstance(value, np.floating) else value
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    if strict and not (value is None or isinstance(value, (str, int, bool))):
        raise NotJsonableError(f"cannot store {type(value).__name__} in JSON; use numbers, "
                               "strings, lists, dicts")
    return value
