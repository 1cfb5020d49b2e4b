"""The simulator side of litebot: the only package that imports pybullet.

``World`` builds the thesis's scene and implements the robot protocol of ``litebot.robot``;
``tasks`` holds the success checks, which read ground truth.
"""

import os as _os
import sys as _sys


def _import_pybullet_quietly() -> None:
    """Import PyBullet with C's stderr sent to /dev/null for that moment: its first import in a
    process greets it there ("pybullet build time: ..."), once in every trial's simulator process
    of ``litebot eval``, where it broke the progress bar, and twice in a run. The descriptor is
    put back at once; nothing else is silenced."""
    if "pybullet" in _sys.modules:
        return
    try:
        saved = _os.dup(2)
    except OSError:  # no stderr to silence
        import pybullet  # noqa: F401
        return
    try:
        null = _os.open(_os.devnull, _os.O_WRONLY)
        try:
            _os.dup2(null, 2)
            import pybullet  # noqa: F401
        finally:
            _os.close(null)
    finally:
        _os.dup2(saved, 2)
        _os.close(saved)


_import_pybullet_quietly()

from .panda import UnreachableError  # noqa: E402
from .world import RendererError, RendererFallbackWarning, World, start_pose  # noqa: E402

__all__ = ["World", "UnreachableError", "RendererError", "RendererFallbackWarning", "start_pose",
           "api_version", "SIMULATORS", "world_class"]

#: Where a simulated world runs: a process of its own (:mod:`litebot.sim.process`) or the caller's.
SIMULATORS = ("process", "inline")


def world_class(simulator: str = "process"):
    """:class:`~litebot.sim.process.WorldProcess` for ``"process"``, :class:`World` for
    ``"inline"``; both build a trial's scene with ``.from_trial(trial, **world_kwargs)``."""
    if simulator not in SIMULATORS:
        raise ValueError(f"unknown simulator placement {simulator!r}; choose one of {list(SIMULATORS)}")
    if simulator == "process":
        from .process import WorldProcess
        return WorldProcess
    return World


def api_version():
    """PyBullet's API version, for the machine record of an evaluation."""
    import pybullet

    return pybullet.getAPIVersion()
