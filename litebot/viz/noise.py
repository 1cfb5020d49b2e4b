"""Figures for the Kabsch-Umeyama notebook: what the SVD does (thesis Figure 3.14) and how the
modified algorithm's errors grow with noise (Figures 4.1 and 4.3), with the slopes against the
number of keypoints.

Drawing functions take matplotlib axes, so they serve a notebook, a widget and a headless test
alike; the ``*_figure`` helpers make a bare :class:`matplotlib.figure.Figure` (no pyplot state).
"""

from __future__ import annotations

from typing import Mapping, Optional, Sequence

import numpy as np

from . import bare_figure

OBJECT_COLOURS = {"lego": "tab:red", "mug": "tab:blue", "ball": "tab:cyan", "jenga": "tab:orange",
                  "domino": "tab:green"}


def _curves(curves) -> list:
    return list(curves.values()) if isinstance(curves, Mapping) else list(curves)


# -- Figure 3.14 ---------------------------------------------------------------------------------
def draw_svd_steps(axes: Sequence, M: np.ndarray) -> tuple:
    """Thesis Figure 3.14: a unit circle and square taken through ``V^T``, then ``Sigma``, then
    ``U``, ending where ``M = U Sigma V^T`` takes them at once.

    Parameters
    ----------
    axes : sequence of 4 matplotlib axes
    M : ndarray of shape (2, 2)

    Returns
    -------
    U, sigma, Vt : the factors, from ``numpy.linalg.svd``.
    """
    M = np.asarray(M, float)
    U, sigma, Vt = np.linalg.svd(M)
    theta = np.linspace(0.0, 2.0 * np.pi, 200)
    circle = np.stack([np.cos(theta), np.sin(theta)])
    square = np.array([[0, 1, 1, 0, 0], [0, 0, 1, 1, 0]], float)
    steps = [("start", np.eye(2)), (r"after $V^T$", Vt), (r"after $\Sigma V^T$", np.diag(sigma) @ Vt),
             (r"after $U \Sigma V^T = M$", U @ np.diag(sigma) @ Vt)]
    reach = 1.1 * max(1.0, sigma[0] * np.sqrt(2.0))
    for ax, (title, A) in zip(axes, steps):
        c, s = A @ circle, A @ square
        ax.plot(c[0], c[1], color="tab:blue")
        ax.fill(s[0], s[1], color="tab:orange", alpha=0.4)
        for e, colour in ((A[:, 0], "tab:red"), (A[:, 1], "tab:green")):  # images of x and y
            ax.annotate("", xy=e, xytext=(0, 0), arrowprops=dict(arrowstyle="->", color=colour))
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_aspect("equal")
        ax.axhline(0, color="0.8", lw=0.5)
        ax.axvline(0, color="0.8", lw=0.5)
        ax.set_title(title)
    return U, sigma, Vt


def svd_figure(M: np.ndarray):
    """:func:`draw_svd_steps` on a fresh 1x4 figure."""
    fig = bare_figure((12, 3.2))
    draw_svd_steps(fig.subplots(1, 4), M)
    fig.tight_layout()
    return fig


# -- Figures 4.1 and 4.3 -------------------------------------------------------------------------
def _level_label(kind: str) -> str:
    return "coordinate noise (m)" if kind == "coordinate" else "pixel noise (px at 1024 px)"


def draw_sensitivity(axes: Sequence, curves, band: bool = False) -> None:
    """One line per object: (a) mean translation error, (b) mean rotation error against noise.

    Parameters
    ----------
    axes : sequence of 2 matplotlib axes
    curves : mapping name -> NoiseCurve, or a sequence of NoiseCurve (of one kind of noise)
    band : bool
        Shade one standard deviation around each mean.
    """
    curves = _curves(curves)
    ax_t, ax_r = axes
    for c in curves:
        colour = OBJECT_COLOURS.get(c.name)
        slope = c.translation_fit[0]
        unit = "" if c.kind == "coordinate" else " m/px"
        label = f"{c.name or 'object'} (k={c.keypoints}, slope {slope:.3g}{unit})"
        ax_t.plot(c.levels, c.translation_m, "o-", ms=3, color=colour, label=label)
        ax_r.plot(c.levels, c.rotation_deg, "o-", ms=3, color=colour, label=f"{c.name} (k={c.keypoints})")
        if band:
            ax_t.fill_between(c.levels, c.translation_m - c.translation_sd_m,
                              c.translation_m + c.translation_sd_m, color=colour, alpha=0.15)
            ax_r.fill_between(c.levels, c.rotation_deg - c.rotation_sd_deg,
                              c.rotation_deg + c.rotation_sd_deg, color=colour, alpha=0.15)
    kind = curves[0].kind if curves else "coordinate"
    for ax, what in ((ax_t, "mean translation error (m)"), (ax_r, "mean rotation error (deg)")):
        ax.set_xlabel(_level_label(kind))
        ax.set_ylabel(what)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig_no = "4.1" if kind == "coordinate" else "4.3"
    runs = curves[0].runs if curves else 0
    ax_t.set_title(f"(a) translation (cf. Figure {fig_no}a), {runs} runs")
    ax_r.set_title(f"(b) rotation (cf. Figure {fig_no}b)")


def sensitivity_figure(curves, band: bool = False):
    """:func:`draw_sensitivity` on a fresh 1x2 figure."""
    fig = bare_figure((11, 4))
    draw_sensitivity(fig.subplots(1, 2), curves, band=band)
    fig.tight_layout()
    return fig


def draw_slopes(ax, tables: Mapping, guides: bool = True) -> None:
    """Slope of error against noise versus the number of keypoints, log-log, one line per object.

    Parameters
    ----------
    ax : matplotlib axes
    tables : mapping name -> SlopeTable
    guides : bool
        Draw ``k^-1/2`` (independent noise averaging out) and ``k^-1`` (the thesis's "inversely
        proportional") through the first point of the first table.
    """
    first = None
    for name, tab in tables.items():
        ax.loglog(tab.keypoints, tab.slopes, "o-", color=OBJECT_COLOURS.get(name),
                  label=f"{name}: slope ~ k^{tab.exponent:.2f}, falls: {tab.decreasing}")
        first = first or tab
    if guides and first is not None and first.slopes[0] > 0:
        k = first.keypoints.astype(float)
        for power, style in ((-0.5, "k--"), (-1.0, "k:")):
            ax.loglog(k, first.slopes[0] * (k / k[0]) ** power, style, lw=1,
                      label=f"k^{power:g} guide")
    metric = first.metric if first is not None else "translation"
    ax.set_xlabel("number of keypoints k")
    ax.set_ylabel(f"{metric} slope")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)


def slope_figure(tables_by_title: Mapping):
    """One axes per entry of ``{title: {name: SlopeTable}}``, side by side."""
    fig = bare_figure((5.5 * len(tables_by_title), 4))
    axes = np.atleast_1d(fig.subplots(1, len(tables_by_title)))
    for ax, (title, tables) in zip(axes, tables_by_title.items()):
        draw_slopes(ax, tables)
        ax.set_title(title)
    fig.tight_layout()
    return fig


def draw_noise_panel(axes: Sequence, curve, reference: Optional[object] = None) -> None:
    """What ``litebot.widgets.noise_panel`` shows: one object's curve for the chosen keypoint
    count, with an optional ``reference`` curve (e.g. all correspondences) drawn faint."""
    ax_t, ax_r = axes
    for ax in axes:
        ax.clear()
    colour = OBJECT_COLOURS.get(curve.name, "tab:blue")
    if reference is not None:
        ax_t.plot(reference.levels, reference.translation_m, "--", color="0.6",
                  label=f"k={reference.keypoints}")
        ax_r.plot(reference.levels, reference.rotation_deg, "--", color="0.6",
                  label=f"k={reference.keypoints}")
    s_t, s_r = curve.translation_fit[0], curve.rotation_fit[0]
    ax_t.errorbar(curve.levels, curve.translation_m, yerr=curve.translation_sd_m, fmt="o-", ms=3,
                  color=colour, capsize=2, label=f"k={curve.keypoints}, slope {s_t:.3g}")
    ax_r.errorbar(curve.levels, curve.rotation_deg, yerr=curve.rotation_sd_deg, fmt="o-", ms=3,
                  color=colour, capsize=2, label=f"k={curve.keypoints}, slope {s_r:.3g}")
    for ax, what in ((ax_t, "mean translation error (m)"), (ax_r, "mean rotation error (deg)")):
        ax.set_xlabel(_level_label(curve.kind))
        ax.set_ylabel(what)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax_t.set_title(f"{curve.name}: {curve.kind} noise, {curve.runs} runs")
