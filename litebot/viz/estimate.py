"""Figures and ground-truth measures for the estimate the robot runs (notebook 07, part 2).

:func:`litebot.estimate.estimate_stages` keeps every stage of one
:func:`~litebot.estimate.estimate_motion`; these draw them: the foreground clusters and the
object picked (:func:`clusters_figure`), the lifted matches against the truth
(:func:`draw_lifted_matches`) and fits of the object's points seen from above
(:func:`draw_fits`).

:func:`lift_stage` and :func:`right_matches` read the simulator's true motion to say which
matches are right; they are for teaching figures and their checks only, never for the pipeline.
"""

from __future__ import annotations

import numpy as np

from litebot.camera import transform_points
from litebot.lifting import Lifted, lift_matches

RIGHT = "#2ca02c"
WRONG = "#d62728"


def lift_stage(matches, obs_live, obs_demo, stage: str | None = None) -> Lifted:
    """The matches that survived ``stage`` (and every stage before it), lifted to the world.

    Parameters
    ----------
    matches : litebot.matching.Matches
    obs_live, obs_demo : Observation
        The captures the matches come from (depth, K, X_WC).
    stage : str, optional
        A key of ``matches.masks`` (``"cross_check"``, ``"gms"``, ``"segmentation"``...); None
        lifts the survivors of every stage (what the estimate lifts).

    Returns
    -------
    Lifted
        ``p_live_W`` and ``p_demo_W`` of shape (M, 3), metres; pairs without depth dropped.
    """
    keep = np.ones(len(matches.query), bool)
    for name, mask in matches.masks.items():
        keep &= mask
        if name == stage:
            break
    else:
        if stage is not None:
            raise KeyError(f"no stage {stage!r}; the matches ran {list(matches.masks)}")
    return lift_matches(matches.uv_live[keep], matches.uv_demo[keep], obs_live.depth,
                        obs_demo.depth, obs_live.K, obs_demo.K, obs_live.X_WC, obs_demo.X_WC,
                        far=obs_live.far)


def right_matches(lifted: Lifted, X_true: np.ndarray, tol_m: float = 0.01) -> np.ndarray:
    """Ground truth: which lifted matches agree with the object's true motion.

    A match is right when its demonstration point, carried by ``X_true`` (demo world to live
    world, ``X_WO_live X_WO_demo^-1``), lands within ``tol_m`` of its live point. A match on the
    table, which did not move, is wrong by this test however well its texture matched: it says
    nothing of the object's motion.

    Returns
    -------
    ndarray of bool, shape (M,)
    """
    if lifted is None or len(lifted.p_live_W) == 0:
        return np.zeros(0, bool)
    moved = transform_points(np.asarray(X_true, float), lifted.p_demo_W)
    return np.linalg.norm(moved - lifted.p_live_W, axis=1) < tol_m


def clusters_figure(stages, obs_live, obs_demo, width: float = 5.5):
    """The two captures with the foreground's proximity clusters coloured and the object's
    cluster outlined in white, and the keypoint inliers of the solve as dots.

    Parameters
    ----------
    stages : litebot.estimate.EstimateStages
        Run with ICP (``points`` set).
    obs_live, obs_demo : Observation
    width : float
        Figure width, inches.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(width, width / 2 + 0.4))
    uv_in_live, uv_in_demo = stages.solve.uv_inliers
    cloud_demo, picked_demo = stages.demo.cloud, stages.points.picked_demo
    for ax, obs, cloud, picked, uv_in, title in (
            (axes[0], obs_live, stages.points.cloud_live, stages.points.picked, uv_in_live, "live"),
            (axes[1], obs_demo, cloud_demo, picked_demo, uv_in_demo, "demonstration")):
        ax.imshow(obs.rgb, alpha=0.55)
        ax.scatter(cloud.uv[:, 0], cloud.uv[:, 1], c=cloud.label, cmap="tab10", s=1, vmin=1,
                   vmax=10)
        ax.scatter(cloud.uv[picked, 0], cloud.uv[picked, 1], s=1, c="white", alpha=0.25)
        if uv_in is not None and len(uv_in):
            ax.scatter(uv_in[:, 0], uv_in[:, 1], s=8, c="yellow", edgecolors="k", linewidths=0.3)
        n = len(np.unique(cloud.label))
        ax.set_title(f"{title}: {n} cluster{'s' if n != 1 else ''}", fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    return fig


def draw_lifted_matches(ax, lifted: Lifted, X_true: np.ndarray, tol_m: float = 0.01,
                        title: str | None = None):
    """Seen from above (world x, y): each lifted match's live point, and its demonstration
    point carried by the true motion, joined; green when within ``tol_m`` (:func:`right_matches`).
    Returns the right-match mask."""
    from matplotlib.collections import LineCollection

    right = right_matches(lifted, X_true, tol_m)
    if len(right):
        moved = transform_points(np.asarray(X_true, float), lifted.p_demo_W)
        for ok, colour in ((False, WRONG), (True, RIGHT)):
            sel = right == ok
            segs = np.stack([lifted.p_live_W[sel, :2], moved[sel, :2]], axis=1)
            ax.add_collection(LineCollection(segs, colors=colour, linewidths=0.5, alpha=0.6))
            ax.scatter(lifted.p_live_W[sel, 0], lifted.p_live_W[sel, 1], s=5, c=colour,
                       label=f"{'right' if ok else 'wrong'}: {int(sel.sum())}")
        ax.legend(fontsize=7, loc="best")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title or f"{int(right.sum())} of {len(right)} matches right", fontsize=9)
    return right


def draw_fits(ax, src: np.ndarray, dst: np.ndarray, fits: dict, max_points: int = 600):
    """Seen from above: the live object's points ``dst`` in grey and the demonstration's
    points ``src`` moved by each motion of ``fits`` (label -> (4, 4)), for comparing fits."""
    step_d = max(1, len(dst) // max_points)
    ax.scatter(dst[::step_d, 0], dst[::step_d, 1], s=2, c="0.6", label="live points")
    step_s = max(1, len(src) // max_points)
    for (label, X), colour in zip(fits.items(), ("C0", "C1", "C3", "C4", "C2")):
        moved = transform_points(np.asarray(X, float), src[::step_s])
        ax.scatter(moved[:, 0], moved[:, 1], s=2, c=colour, label=label)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, markerscale=3, loc="best")
