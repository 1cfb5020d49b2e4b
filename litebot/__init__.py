"""litebot: lightweight one-shot imitation learning on a CPU.

A tutorial package after the MEng thesis *Lightweight One-shot Imitation Learning* (LiteBot).
Importing ``litebot`` is cheap: it loads neither pybullet, ipywidgets nor torch; the names below
load their modules on first use, and ``litebot.sim`` or ``litebot.widgets`` are imported when
you want them.
"""

import importlib

__version__ = "0.1.0"

# name -> module that defines it, loaded on first use
_LAZY = {
    "LiteBot": "bot",
    "Config": "bot",
    "preset": "bot",
    "PRESETS": "bot",
    "Demonstration": "demo",
    "load_demo": ("demo", "load"),
    "load_corpus": "demo",
    "retrieve": "retrieval",
}

__all__ = sorted(_LAZY)


def __getattr__(name):
    if name in _LAZY:
        where = _LAZY[name]
        module, attr = (where, name) if isinstance(where, str) else where
        return getattr(importlib.import_module(f"{__name__}.{module}"), attr)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
