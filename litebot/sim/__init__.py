"""The simulator side of litebot: the only package that imports pybullet.

``World`` builds the thesis's scene and implements the robot protocol of ``litebot.robot``;
``tasks`` holds the success checks, which read ground truth.
"""

from .panda import UnreachableError
from .world import RendererError, RendererFallbackWarning, World, start_pose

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
