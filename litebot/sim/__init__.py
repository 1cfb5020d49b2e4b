"""The simulator side of litebot: the only package that imports pybullet.

``World`` builds the thesis's scene and implements the robot protocol of ``litebot.robot``;
``tasks`` holds the success checks, which read ground truth.
"""

from .panda import UnreachableError
from .world import RendererError, World, start_pose

__all__ = ["World", "UnreachableError", "RendererError", "start_pose", "api_version"]


def api_version():
    """PyBullet's API version, for the machine record of an evaluation."""
    import pybullet

    return pybullet.getAPIVersion()
