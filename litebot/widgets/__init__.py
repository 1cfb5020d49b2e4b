"""ipywidgets panels for the notebooks: the only part of litebot that imports ipywidgets.

Each panel is built by a function that returns the widget and never calls ``display``; its
callbacks are plain litebot functions, so a test can set slider values and read the result
without a browser. ipywidgets is imported lazily, inside the submodules' functions.
"""

import importlib

# name -> submodule that defines it; attributes load on first use, so importing
# litebot.widgets costs nothing.
_PANELS = {
    "rotation_panel": "rotations",
    "pixel_lift_panel": "camera",
    "recorder_panel": "recorder",
    "keypoint_panel": "matching",
    "matching_panel": "matching",
    "filter_panel": "matching",
    "noise_panel": "vision",
    "run_panel": "run",
    "stage_panel": "stages",
    "retrieval_panel": "retrieval",
    "results_panel": "results",
}

__all__ = sorted(_PANELS)


def __getattr__(name):
    if name in _PANELS:
        module = importlib.import_module(f"{__name__}.{_PANELS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
