"""Panels for the vision half of the pipeline (keypoints, matching, filtering, Kabsch-Umeyama).

Each panel is one self-contained section below: a state dataclass, then the function that builds
the panel. Panels return the widget and never call ``display``; their callbacks are plain litebot
functions, so tests drive them headless by setting control values and reading ``panel.state``.
ipywidgets is imported inside each function. To add a panel, append a new section; the registry
in ``litebot.widgets.__init__`` names the function.

Sections: ``noise_panel`` (thesis 4.1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..viz import figure_png as _png

# -- noise_panel (thesis 4.1: sensitivity of the modified Kabsch-Umeyama to noise) ---------------
@dataclass
class NoisePanelState:
    """What the noise panel shows now; updated in place whenever a control changes.

    Attributes
    ----------
    name : str
        The object chosen.
    kind : {"coordinate", "pixel"}
        The noise chosen (4.1.1 or 4.1.2).
    keypoints : int
        Correspondences used per run.
    curve : litebot.noise.NoiseCurve
        The errors shown.
    reference : litebot.noise.NoiseCurve
        The same with every correspondence, drawn faint.
    figure : matplotlib.figure.Figure
    png : bytes
    cache : dict
        Curves already computed, by ``(name, kind, keypoints)``.
    """

    name: str
    kind: str
    keypoints: int
    curve: object = None
    reference: object = None
    figure: object = None
    png: bytes = b""
    cache: dict = field(default_factory=dict, repr=False)


def noise_panel(studies, runs=None, name=None, kind="coordinate", keypoints=None, rng=0):
    """Pick an object, a kind of noise and a number of keypoints; see the errors of Algorithm 1.

    Parameters
    ----------
    studies : mapping name -> litebot.sim.groundtruth.Correspondences
        Precomputed exact correspondences per object (``ground_truth_all``).
    runs : int, optional
        Runs per noise level; ``litebot.noise.default_runs(200, 30)`` by default, so that moving
        a control redraws in well under a second.
    name : str, optional
        The object shown first (the first of ``studies`` by default).
    kind : {"coordinate", "pixel"}
    keypoints : int, optional
        The initial count; the thesis's hand-marked count for the object when known.
    rng : int
        Seed of every curve (the same noise for the same choice).

    Returns
    -------
    ipywidgets.VBox
        Not displayed. ``panel.controls`` maps ``"object"`` (Dropdown), ``"noise"``
        (ToggleButtons) and ``"keypoints"`` (IntSlider) to their widgets; ``panel.state`` is a
        :class:`NoisePanelState` kept up to date.
    """
    import ipywidgets as widgets

    from litebot.noise import default_runs, noise_curve
    from litebot.sim.groundtruth import THESIS_KEYPOINTS
    from litebot.viz import bare_figure
    from litebot.viz.noise import draw_noise_panel

    name = _check_noise_choice(studies, name, kind)
    runs = default_runs(200, 30) if runs is None else int(runs)

    def initial_k(n):
        return max(3, min(studies[n].count, THESIS_KEYPOINTS.get(n, 10)))

    k0 = initial_k(name) if keypoints is None else int(keypoints)
    controls = _noise_controls(widgets, list(studies), name, kind, k0, studies[name].count)
    figure = bare_figure((10, 3.6))
    axes = figure.subplots(1, 2)
    image = widgets.Image(format="png")
    readout = widgets.HTML()
    state = NoisePanelState(name=name, kind=kind, keypoints=k0, figure=figure)

    def curve_for(n, k_, k_all):
        key = (n, k_, k_all)
        if key not in state.cache:
            state.cache[key] = noise_curve(studies[n], k_, runs=runs, keypoints=k_all, rng=rng)
        return state.cache[key]

    quiet = []  # non-empty while object_changed resets the slider: redraw once, not twice

    def update(_change=None):
        if quiet:
            return
        n, k_ = controls["object"].value, controls["noise"].value
        count = controls["keypoints"].value
        state.name, state.kind, state.keypoints = n, k_, count
        state.curve = curve_for(n, k_, count)
        state.reference = curve_for(n, k_, studies[n].count)
        draw_noise_panel(axes, state.curve, state.reference)
        figure.tight_layout()
        state.png = _png(figure)
        image.value = state.png
        readout.value = _noise_readout(n, k_, count, studies[n].count, state.curve)

    def object_changed(change):
        n = change["new"]
        slider = controls["keypoints"]
        quiet.append(True)
        try:
            slider.max = studies[n].count
            slider.value = initial_k(n)
        finally:
            quiet.clear()
        update()

    update()
    controls["object"].observe(object_changed, names="value")
    controls["noise"].observe(update, names="value")
    controls["keypoints"].observe(update, names="value")
    panel = widgets.VBox([widgets.HBox(list(controls.values())), image, readout])
    panel.controls = controls
    panel.state = state
    return panel


def _check_noise_choice(studies, name, kind) -> str:
    """The object to show first (``name``, or the first of ``studies``), once the choice is
    checked."""
    if not studies:
        raise ValueError("noise_panel needs at least one object's correspondences")
    if kind not in ("coordinate", "pixel"):
        raise ValueError(f"kind must be 'coordinate' or 'pixel', got {kind!r}")
    names = list(studies)
    name = names[0] if name is None else name
    if name not in studies:
        raise KeyError(f"no correspondences for {name!r}; have {names}")
    return name


def _noise_controls(widgets, names, name: str, kind: str, keypoints: int, count: int) -> dict:
    """The object Dropdown, the noise ToggleButtons and the keypoints IntSlider (3 to ``count``)."""
    return {
        "object": widgets.Dropdown(options=names, value=name, description="object"),
        "noise": widgets.ToggleButtons(options=["coordinate", "pixel"], value=kind,
                                       description="noise"),
        "keypoints": widgets.IntSlider(value=keypoints, min=3, max=count,
                                       description="keypoints", continuous_update=False),
    }


def _noise_readout(name: str, kind: str, count: int, total: int, curve) -> str:
    """The line under the figure: the translation slope and the rotation error at the largest
    noise, for ``count`` of the object's ``total`` keypoints."""
    s_t = curve.translation_fit[0]
    unit = "m per m of noise" if kind == "coordinate" else "m per pixel"
    return (f"<b>{name}</b>, {kind} noise, {count} of {total} keypoints: "
            f"translation slope {s_t:.4g} {unit}; rotation error at the largest noise "
            f"{curve.rotation_deg[-1]:.1f} deg")
