"""Panels for keypoints (thesis 3.7.1), matching and GMS (3.7.2) and the outlier and segmentation
filters (3.7.2, 5.2).

The callbacks are plain litebot functions (:func:`litebot.keypoints.detect`,
:func:`litebot.matching.brute_force`, :func:`litebot.matching.gms`,
:func:`litebot.matching.outlier_filter`), so what a panel shows can be computed and tested without
a browser. Each panel computes only what its controls change: keypoints are detected once per
detector setting (and cached), brute force once per cross-check / ratio setting, and the figure is
one bare matplotlib ``Figure`` redrawn in place.
"""

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from litebot.keypoints import detect
from litebot.matching import brute_force, gms, outlier_filter, segmentation_filter
from litebot.viz import bare_figure, figure_png
from litebot.widgets._panel import wire


#: Figure sizes in inches: a panel's figure sits beside (or under) its controls in a notebook
#: column, so none is wider than about 6 inches (two 256 px images side by side at 72 dpi).
KEYPOINT_PANEL_SIZE = (4.5, 4.5)
PANEL_SIZE = (6.0, 3.3)
FILTER_PANEL_SIZE = (6.0, 5.0)


def _render(figure):
    return figure_png(figure, dpi=72)


class _Cache(OrderedDict):
    """A small least-recently-used cache: slider positions visited again cost nothing."""

    def __init__(self, size=16):
        super().__init__()
        self.size = size

    def get_or(self, key, compute):
        if key in self:
            self.move_to_end(key)
            return self[key]
        value = self[key] = compute()
        if len(self) > self.size:
            self.popitem(last=False)
        return value


def _style(controls):
    for control in controls.values():
        if hasattr(control, "style") and hasattr(control.style, "description_width"):
            control.style.description_width = "initial"
        if hasattr(control, "continuous_update"):
            control.continuous_update = False  # one redraw per release, not per step dragged over


def _foreground_mask(depth, K):
    from litebot.foreground import foreground_from_depth

    fg = foreground_from_depth(depth, K)
    return fg.mask if fg else None


# -- keypoints -------------------------------------------------------------------------------

@dataclass
class KeypointPanelState:
    """What the keypoint panel shows now.

    Attributes
    ----------
    features : litebot.keypoints.Features
        The keypoints drawn (``len()`` is the count, ``seconds`` the detection time).
    mask : ndarray of bool, shape (H, W), or None
        The foreground mask detection ran under, when the checkbox is on.
    figure : matplotlib.figure.Figure
    png : bytes
    """

    features: object
    mask: object
    figure: object
    png: bytes


def keypoint_params(method, nfeatures, fast_threshold, scale_factor, nlevels):
    """The :func:`litebot.keypoints.detect` parameters the panel's sliders stand for.

    SIFT takes only ``nfeatures`` of these (0 means no limit); FAST's threshold, the pyramid's
    scale factor and its number of levels are ORB's.
    """
    if method == "sift":
        return {"nfeatures": int(nfeatures)}
    return {"nfeatures": int(nfeatures), "fastThreshold": int(fast_threshold),
            "scaleFactor": float(scale_factor), "nlevels": int(nlevels)}


def keypoint_panel(image, depth=None, K=None):
    """ORB / SIFT on one image, with sliders for ORB's main parameters (thesis 3.7.1).

    Parameters
    ----------
    image : ndarray of shape (H, W[, 3]), uint8
    depth : ndarray of shape (H, W), optional
        Metric depth; with ``K`` it enables the foreground-mask checkbox, which restricts detection
        to what stands on the table (:func:`litebot.foreground.foreground_from_depth`).
    K : ndarray of shape (3, 3), optional

    Returns
    -------
    ipywidgets.VBox
        The panel, not displayed. ``panel.controls`` maps ``"method"``, ``"nfeatures"``,
        ``"fastThreshold"``, ``"scaleFactor"``, ``"nlevels"`` and ``"foreground"`` to their
        widgets; ``panel.state`` is a :class:`KeypointPanelState`.
    """
    import ipywidgets as widgets

    from litebot.viz.matching import draw_keypoints

    has_depth = depth is not None and K is not None
    controls = {
        "method": widgets.ToggleButtons(options=[("ORB", "orb"), ("SIFT", "sift")], value="orb",
                                        description="method"),
        "nfeatures": widgets.IntSlider(value=5000, min=0, max=10000, step=100,
                                       description="nfeatures"),
        "fastThreshold": widgets.IntSlider(value=0, min=0, max=60, description="fastThreshold"),
        "scaleFactor": widgets.FloatSlider(value=1.2, min=1.05, max=2.0, step=0.05,
                                           description="scaleFactor"),
        "nlevels": widgets.IntSlider(value=8, min=1, max=12, description="nlevels"),
        "foreground": widgets.Checkbox(value=False, disabled=not has_depth,
                                       description="foreground mask (from depth)"),
    }
    _style(controls)
    figure, ax = bare_figure(KEYPOINT_PANEL_SIZE, 1)
    image_widget = widgets.Image(format="png")
    readout = widgets.HTML()
    features_cache = _Cache()
    mask_cache = {}

    def update(_change=None):
        method = controls["method"].value
        for name in ("fastThreshold", "scaleFactor", "nlevels"):
            controls[name].disabled = method == "sift"
        mask = None
        if controls["foreground"].value and has_depth:
            if "mask" not in mask_cache:
                mask_cache["mask"] = _foreground_mask(depth, K)
            mask = mask_cache["mask"]
        params = keypoint_params(method, controls["nfeatures"].value,
                                 controls["fastThreshold"].value, controls["scaleFactor"].value,
                                 controls["nlevels"].value)
        key = (method, tuple(sorted(params.items())), mask is not None)
        features = features_cache.get_or(key, lambda: detect(image, method, mask=mask, **params))
        draw_keypoints(ax, image, features, mask=mask)
        figure.tight_layout()
        png = _render(figure)
        image_widget.value = png
        readout.value = (f"<b>{len(features)}</b> keypoints in {features.seconds * 1e3:.1f} ms"
                         + (f" <i>({features.message})</i>" if features.message else ""))
        state.features, state.mask, state.png = features, mask, png

    state = KeypointPanelState(features=None, mask=None, figure=figure, png=b"")
    box = widgets.VBox([widgets.HBox([widgets.VBox([*controls.values(), readout]), image_widget])])
    return wire(controls, update, box, controls=controls, state=state)


# -- matching and GMS ------------------------------------------------------------------------

@dataclass
class MatchingPanelState:
    """What the matching panel shows now.

    Attributes
    ----------
    matches : litebot.matching.Matches
        Candidates with a mask per stage; ``matches.counts`` are the counts shown.
    features : tuple of litebot.keypoints.Features
        ``(live, demo)``, detected once when the panel was built.
    figure : matplotlib.figure.Figure
    png : bytes
    """

    matches: object
    features: tuple
    figure: object
    png: bytes


def _features_pair(obs_live, obs_demo, foreground, detector):
    masks = [None, None]
    if foreground:
        masks = [_foreground_mask(o.depth, o.K) for o in (obs_live, obs_demo)]
    return tuple(detect(o.rgb, mask=m, **(detector or {})) for o, m in zip((obs_live, obs_demo), masks))


def matching_panel(obs_live, obs_demo, foreground=False, detector=None):
    """Brute force, cross check, the ratio test and GMS between two captures (thesis 3.7.2).

    ORB keypoints are detected once, when the panel is built; each control change reruns only the
    stages it affects (brute force results are cached per cross-check / ratio setting).

    Parameters
    ----------
    obs_live, obs_demo : litebot.robot.Observation
        Live (left) and demonstration (right) captures.
    foreground : bool
        Detect only on the depth foreground of each image.
    detector : dict, optional
        :func:`litebot.keypoints.detect` parameters (ORB defaults otherwise).

    Returns
    -------
    ipywidgets.VBox
        Not displayed. ``panel.controls`` maps ``"cross_check"``, ``"ratio_test"``, ``"ratio"``,
        ``"gms"``, ``"threshold_factor"``, ``"with_rotation"``, ``"with_scale"`` and ``"grid"``
        to widgets; ``panel.state`` is a :class:`MatchingPanelState`.
    """
    import ipywidgets as widgets

    from litebot.viz.matching import draw_gms_grid, draw_match_stages

    f_live, f_demo = _features_pair(obs_live, obs_demo, foreground, detector)
    controls = {
        "cross_check": widgets.Checkbox(value=True, description="cross check"),
        "ratio_test": widgets.Checkbox(value=False, description="ratio test"),
        "ratio": widgets.FloatSlider(value=0.8, min=0.3, max=1.0, step=0.05, description="ratio"),
        "gms": widgets.Checkbox(value=True, description="GMS"),
        "threshold_factor": widgets.FloatSlider(value=6.0, min=0.5, max=12.0, step=0.5,
                                                description="thresholdFactor"),
        "with_rotation": widgets.Checkbox(value=False, description="withRotation"),
        "with_scale": widgets.Checkbox(value=False, description="withScale"),
        "grid": widgets.Checkbox(value=True, description="draw GMS grid"),
    }
    _style(controls)
    figure, ax = bare_figure(PANEL_SIZE, 1)
    image_widget = widgets.Image(format="png")
    readout = widgets.HTML()
    bf_cache = _Cache()
    gms_cache = _Cache()

    def update(_change=None):
        c = {k: w.value for k, w in controls.items()}
        controls["ratio"].disabled = not c["ratio_test"]  # the ratio only acts in the ratio test
        for name in ("threshold_factor", "with_rotation", "with_scale", "grid"):
            controls[name].disabled = not c["gms"]  # GMS's own controls do nothing without it
        ratio = float(c["ratio"]) if c["ratio_test"] else None
        bf_key = (c["cross_check"], ratio)
        matches = bf_cache.get_or(bf_key, lambda: brute_force(f_live, f_demo, c["cross_check"], ratio))
        if c["gms"] and len(matches.query):
            key = (*bf_key, c["threshold_factor"], c["with_rotation"], c["with_scale"])
            matches = gms_cache.get_or(key, lambda: matches.with_stage("gms", gms(
                matches, with_rotation=c["with_rotation"], with_scale=c["with_scale"],
                threshold_factor=c["threshold_factor"])))
        offset = draw_match_stages(ax, obs_live.rgb, obs_demo.rgb, matches)
        if c["gms"] and c["grid"]:
            draw_gms_grid(ax, obs_live.rgb.shape)
            draw_gms_grid(ax, obs_demo.rgb.shape, offset=offset)
        figure.tight_layout()
        png = _render(figure)
        image_widget.value = png
        readout.value = "<br>".join(f"{k}: <b>{v}</b>" for k, v in matches.counts.items())
        state.matches, state.png = matches, png

    state = MatchingPanelState(matches=None, features=(f_live, f_demo), figure=figure, png=b"")
    box = widgets.VBox([widgets.HBox([widgets.VBox([*controls.values(), readout]), image_widget])])
    return wire(controls, update, box, controls=controls, state=state)


# -- the outlier filter and the segmentation filter ------------------------------------------

@dataclass
class FilterPanelState:
    """What the filter panel shows now.

    Attributes
    ----------
    matches : litebot.matching.Matches
        Brute force + cross check + GMS (computed once), then the segmentation stage when its
        checkbox is on, then ``"outlier"``.
    outlier : litebot.matching.OutlierResult
        The outlier filter on the matches that reached it (``matches.details["outlier"]``).
    figure : matplotlib.figure.Figure
    png : bytes
    """

    matches: object
    outlier: object
    figure: object
    png: bytes


def segmentation_maps(obs_live, obs_demo, source):
    """Label maps for the segmentation filter (thesis 5.2) and their background label.

    ``"simulator"`` is PyBullet's body ids (sim only; -1 is nothing); ``"depth"`` is the depth
    foreground a real RGB-D camera can give (:func:`litebot.foreground.foreground_from_depth`),
    one label for everything standing on the table.

    Returns
    -------
    (seg_live, seg_demo, background)
    """
    if source == "simulator":
        if obs_live.segmentation is None or obs_demo.segmentation is None:
            raise ValueError("the simulator's segmentation is missing (a real camera has none); "
                             "use source='depth'")
        return obs_live.segmentation, obs_demo.segmentation, -1
    if source == "depth":
        masks = [_foreground_mask(o.depth, o.K) for o in (obs_live, obs_demo)]
        masks = [np.zeros(o.depth.shape, bool) if m is None else m
                 for m, o in zip(masks, (obs_live, obs_demo))]
        return masks[0], masks[1], False
    raise ValueError(f"source must be 'simulator' or 'depth', got {source!r}")


def filter_panel(obs_live, obs_demo, foreground=False, detector=None, gms_params=None):
    """The outlier filter's sliders, its curves, and the segmentation filter (thesis 3.7.2, 5.2).

    Matches are ORB + brute force with cross check + GMS, computed once when the panel is built;
    the controls rerun only the filters.

    Parameters
    ----------
    obs_live, obs_demo : litebot.robot.Observation
    foreground : bool
        Detect keypoints only on each image's depth foreground.
    detector, gms_params : dict, optional
        Passed to :func:`litebot.keypoints.detect` and :func:`litebot.matching.gms`.

    Returns
    -------
    ipywidgets.VBox
        Not displayed. ``panel.controls`` maps ``"threshold"``, ``"max_share"``,
        ``"segmentation"`` and ``"source"`` to widgets; ``panel.state`` is a
        :class:`FilterPanelState`.
    """
    import ipywidgets as widgets

    from litebot.viz.matching import draw_match_stages, draw_outlier_curves

    f_live, f_demo = _features_pair(obs_live, obs_demo, foreground, detector)
    base = brute_force(f_live, f_demo, cross_check=True)
    if len(base.query):
        base = base.with_stage("gms", gms(base, **(gms_params or {})))
    controls = {
        "threshold": widgets.FloatSlider(value=0.05, min=0.005, max=0.5, step=0.005,
                                         readout_format=".3f", description="threshold (rad)"),
        "max_share": widgets.FloatSlider(value=0.3, min=0.0, max=1.0, step=0.05,
                                         description="max share"),
        "segmentation": widgets.Checkbox(value=False, description="segmentation filter (5.2)"),
        "source": widgets.ToggleButtons(options=[("simulator", "simulator"), ("depth", "depth")],
                                        value="simulator", description="labels"),
    }
    _style(controls)
    figure = bare_figure(FILTER_PANEL_SIZE)
    # the matches across the top, the two curves side by side under them: a column's width
    grid = figure.add_gridspec(2, 2, height_ratios=[1.5, 1])
    ax_matches = figure.add_subplot(grid[0, :])
    ax_curve, ax_diff = figure.add_subplot(grid[1, 0]), figure.add_subplot(grid[1, 1])
    image_widget = widgets.Image(format="png")
    readout = widgets.HTML()
    seg_cache = _Cache(4)

    def update(_change=None):
        c = {k: w.value for k, w in controls.items()}
        controls["source"].disabled = not c["segmentation"]
        matches = base
        if c["segmentation"] and len(matches.query):
            def seg_stage():
                seg_live, seg_demo, background = segmentation_maps(obs_live, obs_demo, c["source"])
                return base.with_stage("segmentation", segmentation_filter(
                    base.uv_live, base.uv_demo, seg_live, seg_demo, background))
            matches = seg_cache.get_or(c["source"], seg_stage)
        keep = matches.final
        result = outlier_filter(matches.uv_live[keep], matches.uv_demo[keep],
                                threshold=c["threshold"], max_share=c["max_share"])
        if len(matches.query):
            matches = matches.with_stage("outlier", result.mask, detail=result)
        draw_match_stages(ax_matches, obs_live.rgb, obs_demo.rgb, matches,
                          stages=[s for s in ("segmentation", "outlier") if s in matches.masks])
        draw_outlier_curves(ax_curve, ax_diff, result)
        figure.tight_layout()
        png = _render(figure)
        image_widget.value = png
        readout.value = (" &rarr; ".join(f"{k}: <b>{v}</b>" for k, v in matches.counts.items())
                         + f"<br>outlier filter: {len(result.spikes)} spikes, "
                         f"{result.n_removed} removed, at most {result.max_removed} "
                         f"of {len(result.mask)} may be (max share)")
        state.matches, state.outlier, state.png = matches, result, png

    state = FilterPanelState(matches=None, outlier=None, figure=figure, png=b"")
    box = widgets.VBox([widgets.HBox([*controls.values()]), readout, image_widget])
    return wire(controls, update, box, controls=controls, state=state)
