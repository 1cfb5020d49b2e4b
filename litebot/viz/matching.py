"""Figures for keypoints and matching (thesis 3.7, 4.2, 5.2): keypoints, matches, GMS's grid and
the outlier filter's curves.

Matches are drawn as the thesis draws them (Figures 3.10, 3.12, 4.5): the live image on the left,
the demonstration on the right, one line per match. Every function draws into axes it is given,
so the notebooks (pyplot) and the panels (a bare ``Figure``) share them.

:func:`match_error_px` reads the simulator's ground truth (segmentation, object poses) to say which
matches are right; it is for teaching figures only, never for the pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Colour of the matches that survive every stage, and of each stage's removals.
KEPT = "#2ca02c"
STAGE_COLOURS = {"cross_check": "#9467bd", "ratio": "#8c564b", "gms": "#d62728",
                 "segmentation": "#ff7f0e", "outlier": "#1f77b4"}
OTHER = "#7f7f7f"

#: OpenCV's GMS splits each image into a 20 x 20 grid of cells (Bian et al. 2017).
GMS_GRID = 20


def side_by_side(image_live: np.ndarray, image_demo: np.ndarray) -> tuple:
    """The two images in one canvas, live left, demonstration right.

    Returns
    -------
    canvas : ndarray of shape (max(H, H'), W + W', 3), uint8
    offset : float
        What to add to a demonstration ``u`` to draw it on the canvas (``W``).
    """
    a, b = _rgb(image_live), _rgb(image_demo)
    h = max(a.shape[0], b.shape[0])
    canvas = np.zeros((h, a.shape[1] + b.shape[1], 3), np.uint8)
    canvas[:a.shape[0], :a.shape[1]] = a
    canvas[:b.shape[0], a.shape[1]:] = b
    return canvas, float(a.shape[1])


def _rgb(image):
    image = np.asarray(image)
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    return image[:, :, :3]


def _show(ax, image, title=None):
    # extent puts pixel centres at +0.5, this package's continuous uv convention
    h, w = image.shape[:2]
    ax.imshow(image, extent=(0, w, h, 0), interpolation="nearest")
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=9)


def draw_keypoints(ax, image: np.ndarray, features, mask: np.ndarray | None = None,
                   colour: str = "#ffdd00", title: str | None = None, size: float = 4.0):
    """Keypoints as dots over their image; a detection mask, if given, dims what it excluded.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    image : ndarray of shape (H, W[, 3])
    features : litebot.keypoints.Features
    mask : ndarray of bool, shape (H, W), optional
        The mask detection ran under (e.g. ``foreground_from_depth(...).mask``).
    """
    ax.clear()
    shown = _rgb(image)
    if mask is not None:
        shown = np.where(np.asarray(mask, bool)[:, :, None], shown, shown // 3)
    if title is None:
        title = (f"{features.method.upper()}: {len(features)} keypoints, "
                 f"{features.seconds * 1e3:.0f} ms")
    _show(ax, shown, title)
    if len(features):
        ax.scatter(features.uv[:, 0], features.uv[:, 1], s=size, c=colour, linewidths=0)


def _lines(ax, uv_live, uv_demo, offset, colour, width=0.6, alpha=0.8, label=None):
    from matplotlib.collections import LineCollection

    if len(uv_live) == 0:
        return
    segments = np.stack([uv_live, uv_demo + [offset, 0.0]], axis=1)
    ax.add_collection(LineCollection(segments, colors=colour, linewidths=width, alpha=alpha,
                                     label=label))
    ax.scatter(segments[:, :, 0].ravel(), segments[:, :, 1].ravel(), s=2, c=colour, linewidths=0)


def draw_matches(ax, image_live: np.ndarray, image_demo: np.ndarray, uv_live: np.ndarray,
                 uv_demo: np.ndarray, keep: np.ndarray | None = None, title: str | None = None,
                 kept_colour: str = KEPT, removed_colour: str = "#d62728",
                 show_removed: bool = True, max_lines: int = 1500, rng=0):
    """Matches as lines from the live image (left) to the demonstration (right).

    Parameters
    ----------
    uv_live, uv_demo : ndarray of shape (N, 2)
        The two ends of each match, pixels.
    keep : ndarray of bool, shape (N,), optional
        Matches to draw in ``kept_colour``; the others in ``removed_colour`` (if ``show_removed``).
    max_lines : int
        Draw at most this many lines of each kind, a random subset, so that thousands stay legible.
    """
    ax.clear()
    canvas, offset = side_by_side(image_live, image_demo)
    _show(ax, canvas, title)
    uv_live, uv_demo = np.asarray(uv_live, float), np.asarray(uv_demo, float)
    keep = np.ones(len(uv_live), bool) if keep is None else np.asarray(keep, bool)
    rng = np.random.default_rng(rng)
    for sel, colour, label in ((~keep, removed_colour, "removed"), (keep, kept_colour, "kept")):
        if label == "removed" and not show_removed:
            continue
        idx = _subset(np.flatnonzero(sel), max_lines, rng)
        _lines(ax, uv_live[idx], uv_demo[idx], offset, colour, label=f"{label} ({int(sel.sum())})")
    return offset


def _subset(idx, n, rng):
    return idx if len(idx) <= n else np.sort(rng.choice(idx, n, replace=False))


def removed_by(matches) -> np.ndarray:
    """Name of the stage that removed each candidate ("" for survivors), ndarray of str, (N,)."""
    out = np.full(len(matches.query), "", dtype=object)
    alive = np.ones(len(matches.query), bool)
    for name, mask in matches.masks.items():
        out[alive & ~mask] = name
        alive &= mask
    return out


def draw_match_stages(ax, image_live: np.ndarray, image_demo: np.ndarray, matches,
                      stages=None, title: str | None = None, max_lines: int = 1500, rng=0,
                      legend: bool = True):
    """Every candidate coloured by the stage that removed it; survivors in green.

    Parameters
    ----------
    matches : litebot.matching.Matches
    stages : sequence of str, optional
        Stages whose removals to draw (default all); the others are left out of the picture.
    """
    ax.clear()
    canvas, offset = side_by_side(image_live, image_demo)
    counts = matches.counts
    if title is None:
        title = "  ->  ".join(f"{k} {v}" for k, v in counts.items())
    _show(ax, canvas, title)
    by = removed_by(matches)
    rng = np.random.default_rng(rng)
    stages = list(matches.masks) if stages is None else list(stages)
    for name in [*stages, ""]:
        idx = _subset(np.flatnonzero(by == name), max_lines, rng)
        colour = KEPT if name == "" else STAGE_COLOURS.get(name, OTHER)
        label = f"kept ({int((by == '').sum())})" if name == "" else \
            f"removed by {name} ({int((by == name).sum())})"
        _lines(ax, matches.uv_live[idx], matches.uv_demo[idx], offset, colour, label=label,
               width=0.9 if name == "" else 0.5)
    if legend:
        ax.legend(loc="lower center", fontsize=7, ncol=3, framealpha=0.8)
    return offset


def draw_gms_grid(ax, shape, offset: float = 0.0, cells: int = GMS_GRID, colour: str = "white",
                  alpha: float = 0.35):
    """GMS's grid of ``cells`` x ``cells`` over an image of numpy ``shape`` drawn at ``offset``.

    GMS scores each match by how many matches share its pair of cells (and the 8 neighbours);
    drawing the grid shows how large a "neighbourhood" is at this image size.
    """
    h, w = shape[:2]
    for x in np.linspace(0, w, cells + 1):
        ax.axvline(offset + x, color=colour, lw=0.4, alpha=alpha)
    for y in np.linspace(0, h, cells + 1):
        ax.plot([offset, offset + w], [y, y], color=colour, lw=0.4, alpha=alpha)


def draw_outlier_curves(ax_curve, ax_diff, result, title: str | None = None):
    """The outlier filter's sorted deviation curve and its finite difference (Figures 3.11, 3.13).

    The threshold is drawn on the difference, every spike marked, and the split (the first spike
    that removes at most ``max_share`` of the matches) drawn as a vertical line on both.

    Parameters
    ----------
    result : litebot.matching.OutlierResult
    """
    ax_curve.clear()
    ax_diff.clear()
    n = len(result.deviation)
    x = np.arange(n)
    ax_curve.plot(x, result.deviation, color="k", lw=1)
    ax_curve.set_ylabel("deviation from mean direction (rad)", fontsize=8)
    ax_diff.plot(x[:-1] + 0.5, result.difference, color="#1f77b4", lw=1)
    ax_diff.axhline(result.threshold, color="#d62728", ls="--", lw=0.8,
                    label=f"threshold {result.threshold:g} rad")
    if len(result.spikes):
        ax_diff.scatter(result.spikes + 0.5, result.difference[result.spikes], s=12, c="#d62728",
                        zorder=3, label=f"spikes ({len(result.spikes)})")
    ax_diff.set_ylabel("finite difference (rad)", fontsize=8)
    ax_diff.set_xlabel("matches, sorted by deviation", fontsize=8)
    if result.split < n:
        for ax in (ax_curve, ax_diff):
            ax.axvline(result.split - 0.5, color="#ff7f0e", lw=1.2)
        ax_curve.axvspan(result.split - 0.5, n, color="#ff7f0e", alpha=0.15)
        label = f"split: {n - result.split} of {n} removed"
    else:
        label = f"no split: all {n} kept"
    ax_curve.set_title(title or label, fontsize=9)
    ax_diff.legend(fontsize=7, loc="upper left")
    for ax in (ax_curve, ax_diff):
        ax.tick_params(labelsize=7)
        ax.set_xlim(-0.5, max(n - 0.5, 0.5))


def match_error_px(uv_live: np.ndarray, uv_demo: np.ndarray, demo, live, demo_bodies,
                   motions) -> np.ndarray:
    """Ground truth: how far each match's live end lies from where its demo point truly went.

    The demonstration end is lifted with the demonstration depth, moved by the true motion of the
    body under it (``X_WO_live X_WO_demo^-1``; the identity for the table and everything static)
    and projected into the live view. Simulator only: it reads segmentation and object poses.

    Parameters
    ----------
    uv_live, uv_demo : ndarray of shape (N, 2)
    demo, live : litebot.robot.Observation
        Captures with segmentation.
    demo_bodies : sequence of int
        Body ids of the moved object in the demonstration's segmentation.
    motions : sequence of ndarray of shape (4, 4)
        The true motion of each of those bodies, e.g. ``ScenePair.motions``.

    Returns
    -------
    error : ndarray of shape (N,)
        Pixels; a match is "correct" when this is within a few pixels.
    """
    from litebot.camera import pixels_to_world, project_points

    uv_live = np.asarray(uv_live, float).reshape(-1, 2)
    uv_demo = np.asarray(uv_demo, float).reshape(-1, 2)
    h, w = demo.depth.shape
    cols = np.clip(np.floor(uv_demo[:, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.floor(uv_demo[:, 1]).astype(int), 0, h - 1)
    label = demo.segmentation[rows, cols]
    X = np.repeat(np.eye(4)[None], len(uv_demo), axis=0)
    for body, motion in zip(demo_bodies, motions):
        X[label == body] = motion
    p_demo_W = pixels_to_world(uv_demo, demo.depth[rows, cols], demo.K, demo.X_WC)
    p_live_W = np.einsum("nij,nj->ni", X[:, :3, :3], p_demo_W) + X[:, :3, 3]
    uv_true, _ = project_points(p_live_W, live.K, live.X_WC)
    return np.linalg.norm(uv_true - uv_live, axis=1)


def on_bodies(uv: np.ndarray, segmentation: np.ndarray, bodies) -> np.ndarray:
    """Ground truth: whether each pixel lies on one of ``bodies`` (simulator segmentation)."""
    uv = np.asarray(uv, float).reshape(-1, 2)
    h, w = segmentation.shape
    cols = np.clip(np.floor(uv[:, 0]).astype(int), 0, w - 1)
    rows = np.clip(np.floor(uv[:, 1]).astype(int), 0, h - 1)
    return np.isin(segmentation[rows, cols], list(bodies))


@dataclass(frozen=True)
class PoseError:
    """How far the motion solved from some matches lies from the simulator's truth.

    Attributes
    ----------
    n : int
        Matches with valid depth at both ends, the ones Algorithm 1 used.
    translation_m : float
        Distance between where the estimate moves the object's demonstration origin and where the
        object truly is in the live scene, metres; ``inf`` when fewer than 3 matches lift.
    rotation_deg : float
        Geodesic angle between the estimated and the true rotation, degrees; ``inf`` likewise.
    """

    n: int
    translation_m: float
    rotation_deg: float


def pose_error(uv_live: np.ndarray, uv_demo: np.ndarray, pair, body: int = 0) -> PoseError:
    """Ground truth: lift matches to 3-D with depth, solve Algorithm 1, compare with the truth.

    Both ends are lifted into the world frame with their capture's depth and camera pose
    (:func:`litebot.lifting.lift_matches`), the modified Kabsch-Umeyama (thesis 3.8, Algorithm 1,
    no RANSAC) moves the demonstration points onto the live ones, and that motion is compared
    with ``pair.motions[body]`` (``X_WO_live X_WO_demo^-1``). Simulator only, for teaching
    figures: it is how a notebook turns a filter's threshold into a pose error.

    Parameters
    ----------
    uv_live, uv_demo : ndarray of shape (N, 2)
        Kept matches, pixels.
    pair : litebot.sim.groundtruth.ScenePair
    body : int
        Which of the object's bodies gives the true motion (0 for single-body objects).

    Returns
    -------
    PoseError
    """
    from litebot.kabsch import modified_kabsch_umeyama
    from litebot.lifting import lift_matches
    from litebot.metrics import rotation_error

    lifted = lift_matches(uv_live, uv_demo, pair.live.depth, pair.demo.depth, pair.live.K,
                          pair.demo.K, pair.live.X_WC, pair.demo.X_WC, far=pair.live.far)
    if len(lifted) < 3:
        return PoseError(len(lifted), float("inf"), float("inf"))
    fit = modified_kabsch_umeyama(lifted.p_live_W, lifted.p_demo_W)
    if not fit:
        return PoseError(len(lifted), float("inf"), float("inf"))
    X_est, X_true = fit.as_matrix(), pair.motions[body]
    origin_demo = pair.X_WO_demo[body][:3, 3]
    moved = X_est[:3, :3] @ origin_demo + X_est[:3, 3]
    return PoseError(len(lifted), float(np.linalg.norm(moved - pair.X_WO_live[body][:3, 3])),
                     rotation_error(X_est[:3, :3], X_true[:3, :3]))
