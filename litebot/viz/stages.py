"""Figures of a demonstration's stages (thesis 5.1): each stage's context, and where its keyframes
go, for notebook 11 and its stage panel (:func:`litebot.widgets.stage_panel`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..camera import project_points
from ..demo import keyframes_to_poses


@dataclass(frozen=True)
class KeyframeInStage:
    """Keyframe ``keyframe`` of a demonstration, seen from its stage (:func:`keyframe_in_stage`).

    Attributes
    ----------
    keyframe : int
    stage : int
        The stage it belongs to, 0 first.
    stage_keyframes : tuple of 2 int
        That stage's ``(start, stop)``.
    position : ndarray of shape (3,)
        The keyframe's end-effector position, world frame, metres.
    gripper_closed : bool
    uv : ndarray of shape (2,) or None
        Where the position projects in the stage's context image, pixels; None when it falls
        behind its camera or outside the image.
    """

    keyframe: int
    stage: int
    stage_keyframes: tuple
    position: np.ndarray
    gripper_closed: bool
    uv: Optional[np.ndarray]

    def describe(self) -> str:
        a, b = self.stage_keyframes
        where = np.round(self.position, 3).tolist()
        return (f"keyframe {self.keyframe}: stage {self.stage + 1} (keyframes {a}-{b - 1}), "
                f"end effector at {where} m, gripper {'closed' if self.gripper_closed else 'open'}"
                + ("" if self.uv is not None else "; out of the stage's context view"))


def keyframe_in_stage(demo, keyframe: int) -> KeyframeInStage:
    """Which stage keyframe ``keyframe`` of ``demo`` belongs to, and where it projects in that
    stage's context image (the end effector's position: the wrist camera stood there or
    looks towards it).

    Raises
    ------
    IndexError
        For a keyframe the demonstration has not.
    """
    n = len(demo.keyframes)
    if not 0 <= keyframe < n:
        raise IndexError(f"keyframe {keyframe} of a demonstration with {n} keyframes")
    stage = max(i for i, s in enumerate(demo.stages) if s.start <= keyframe)
    r = demo.stage_range(stage)
    poses, gripper = keyframes_to_poses(demo.keyframes)
    p = poses[keyframe][:3, 3]
    context = demo.stages[stage].context
    uv, z = project_points(p[None], context.K, context.X_WC)
    h, w = context.depth.shape
    inside = z[0] > 0 and 0 <= uv[0, 0] < w and 0 <= uv[0, 1] < h
    return KeyframeInStage(keyframe, stage, (r.start, r.stop), p, bool(gripper[keyframe]),
                           uv[0] if inside else None)


def draw_stage_context(ax, demo, stage: int, mark: Optional[KeyframeInStage] = None):
    """Stage ``stage``'s context image, titled with its keyframes; with ``mark``, that keyframe's
    end-effector position projected into it."""
    r = demo.stage_range(stage)
    ax.imshow(demo.stages[stage].context.rgb)
    ax.set_title(f"stage {stage + 1}: keyframes {r.start}-{r.stop - 1}", fontsize=9)
    if mark is not None and mark.uv is not None:
        ax.plot(*mark.uv, "r+", ms=14, mew=2)
    ax.axis("off")
    return ax


def stages_figure(demo):
    """Every stage's context side by side, and a top view of the keyframes coloured by stage."""
    import matplotlib.pyplot as plt

    n = len(demo.stages)
    fig, axes = plt.subplots(1, n + 1, figsize=(3.2 * (n + 1), 3.2))
    for i in range(n):
        draw_stage_context(axes[i], demo, i)
    ax = axes[-1]
    poses, gripper = keyframes_to_poses(demo.keyframes)
    for i in range(n):
        r = demo.stage_range(i)
        xy = poses[r.start:r.stop, :2, 3]
        ax.plot(xy[:, 0], xy[:, 1], "o-", label=f"stage {i + 1}")
        ax.plot(*demo.stages[i].context.X_WE[:2, 3], "k*", ms=9)
    closed = np.flatnonzero(np.diff(gripper.astype(int)) != 0) + 1
    ax.plot(poses[closed, 0, 3], poses[closed, 1, 3], "kx", ms=8, label="gripper change")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("keyframes from above (* context poses)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
