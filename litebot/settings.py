"""Dotted settings of nested config dataclasses: ``"estimate.gms.threshold_factor"`` names
``config.estimate.gms["threshold_factor"]``.

One reading of the names for every place that takes them: ``litebot eval``'s overrides
(:func:`litebot.evaluate.make_config`, ``--set``) and the settings a sweep varies
(:func:`litebot.sweep.sweep_settings`). An unknown name raises :class:`KeyError` naming the
fields or keys there are (:class:`SettingError`, a :class:`KeyError`).
"""

from __future__ import annotations

import dataclasses
import json
from typing import Sequence

__all__ = ["SettingError", "parse_setting", "with_setting", "setting_value"]


class SettingError(KeyError):
    """A dotted name that names no setting; the message lists the ones there are."""

    def __str__(self) -> str:  # the message as written, not KeyError's quoted repr
        return str(self.args[0]) if self.args else ""


def _replace(obj, parts: Sequence[str], value):
    head, rest = parts[0], parts[1:]
    if isinstance(obj, dict):
        if head not in obj:
            raise SettingError(f"no key {head!r}; known: {sorted(obj)}")
        return {**obj, head: _replace(obj[head], rest, value) if rest else value}
    if not dataclasses.is_dataclass(obj) or head not in {f.name for f in dataclasses.fields(obj)}:
        known = sorted(f.name for f in dataclasses.fields(obj)) if dataclasses.is_dataclass(obj) else []
        raise SettingError(f"no field {head!r} in {type(obj).__name__}; known: {known}")
    inner = getattr(obj, head)
    return dataclasses.replace(obj, **{head: _replace(inner, rest, value) if rest else value})


def with_setting(config, name: str, value):
    """``config`` with the setting at the dotted ``name`` replaced by ``value``.

    Dots reach into nested dataclasses and dicts: ``"align.threshold_mm"`` is
    ``config.align.threshold_mm``, ``"estimate.gms.threshold_factor"`` the GMS parameter
    ``config.estimate.gms["threshold_factor"]``.

    Raises
    ------
    SettingError
        A :class:`KeyError`, for a name that does not exist, naming the fields that do.

    Examples
    --------
    >>> from litebot.bot import Config
    >>> with_setting(Config(), "estimate.gms.threshold_factor", 3.0).estimate.gms["threshold_factor"]
    3.0
    """
    return _replace(config, name.split("."), value)


def setting_value(config, name: str):
    """The value of the setting at the dotted ``name`` (see :func:`with_setting`).

    Raises
    ------
    SettingError
        A :class:`KeyError`, for a name that does not exist.
    """
    obj = config
    for part in name.split("."):
        try:
            obj = obj[part] if isinstance(obj, dict) else getattr(obj, part)
        except (KeyError, AttributeError):
            raise SettingError(f"no setting {name!r}: {type(obj).__name__} has no {part!r}") from None
    return obj


def parse_setting(text: str) -> tuple:
    """``(name, value)`` from ``"NAME=VALUE"``, as ``--set`` takes it on the command line: the
    value read as JSON (``6``, ``2.5``, ``true``, ``[1, 2]``, ``null``), ``None``/``none`` as
    None, anything else as the string itself.

    Raises
    ------
    ValueError
        Text without an ``=``.

    Examples
    --------
    >>> parse_setting("estimate.n_yaw=6"), parse_setting("method=orb")
    (('estimate.n_yaw', 6), ('method', 'orb'))
    >>> parse_setting("align.window_margin=None")
    ('align.window_margin', None)
    """
    name, sep, value = text.partition("=")
    if not sep:
        raise ValueError(f"a setting is NAME=VALUE (e.g. image_size=256), got {text!r}")
    if value in ("None", "none"):  # Python's spelling of JSON's null, as the fields show it
        return name, None
    try:
        return name, json.loads(value)
    except json.JSONDecodeError:
        return name, value
