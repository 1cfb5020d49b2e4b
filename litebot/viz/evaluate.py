"""Figures of an evaluation sweep (thesis 4.2): Figure 4.6's success chart and robustness curves."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Dict, Sequence

import numpy as np
from matplotlib.figure import Figure

from ..scenes import task_names


def _success_bars(ax, runs, tasks) -> None:
    """Grouped bars: one group per object, one bar per run, success rate in per cent."""
    from ..evaluate import run_label
    width = 0.8 / max(len(runs), 1)
    x = np.arange(len(tasks))
    for i, run in enumerate(runs):
        rates = [100 * run["summary"]["per_task"].get(t, {}).get("success_rate", np.nan) for t in tasks]
        ax.bar(x - 0.4 + width * (i + 0.5), rates, width, label=run_label(run, runs))
    ax.set_xticks(x, [t.capitalize() for t in tasks])
    ax.set_ylim(0, 105)


def success_figure(results: dict, figsize=(8.0, 3.6)) -> Figure:
    """Figure 4.6: grouped bars, the success rate per object for each run (method or preset).

    Parameters
    ----------
    results : dict
        What ``results.json`` holds (:func:`litebot.evaluate.run_sweep`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    runs = results["runs"]
    tasks = [t for t in task_names() if any(t in r["summary"]["per_task"] for r in runs)]
    fig = Figure(figsize=figsize)
    ax = fig.add_subplot()
    _success_bars(ax, runs, tasks)
    ax.set_ylabel("success rate (%)")
    ax.set_title(f"Success per object, suite {results['suite']!r} (cf. thesis Figure 4.6)")
    ax.legend(fontsize=7, ncol=2 if len(runs) > 4 else 1, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.grid(axis="y", alpha=0.3)
    return fig


def robustness_figure(curves: Dict[str, Sequence[tuple]], xlabels: Dict[str, str],
                      figsize=(9.0, 3.0)) -> Figure:
    """One panel per sim-to-real knob: overall success rate against the knob's size.

    Parameters
    ----------
    curves : dict of str -> sequence of (float, float)
        For each knob (e.g. ``"rgb_noise"``), its (size, success rate in [0, 1]) points.
    xlabels : dict of str -> str
        Axis label of each knob, with its unit.
    """
    fig = Figure(figsize=figsize)
    axes = fig.subplots(1, max(len(curves), 1), squeeze=False)[0]
    for ax, (knob, points) in zip(axes, curves.items()):
        xs, ys = zip(*points) if points else ((), ())
        ax.plot(xs, 100 * np.asarray(ys, float), "o-")
        ax.set_xlabel(xlabels.get(knob, knob))
        ax.set_ylim(0, 105)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success rate (%)")
    fig.tight_layout()
    return fig


def success_comparison_figure(results: dict, thesis_results: dict, figsize=(11.0, 3.4)) -> Figure:
    """Our success per object beside Figure 4.6's (the thesis's Table 4.2 success rates).

    Parameters
    ----------
    results : dict
        Our ``results.json``.
    thesis_results : dict
        The thesis's rows in the same shape (:func:`litebot.report.thesis_as_results`).

    Returns
    -------
    matplotlib.figure.Figure
        Two panels sharing the y axis: ours on the left, the thesis's on the right.
    """
    fig = Figure(figsize=figsize)
    axes = fig.subplots(1, 2, sharey=True)
    tasks = [t for t in task_names() if any(t in r["summary"]["per_task"] for r in results["runs"])]
    for ax, res, title in ((axes[0], results, f"ours: suite {results['suite']!r}"),
                           (axes[1], thesis_results, "thesis: Figure 4.6 (Table 4.2's s)")):
        runs = res["runs"]
        _success_bars(ax, runs, tasks)
        ax.set_title(title, fontsize=9)
        ax.legend(fontsize=6, loc="upper left", bbox_to_anchor=(1.0, 1.0))
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("success rate (%)")
    fig.tight_layout()
    return fig


def write_success_png(results: dict, out) -> Path:
    """Draw :func:`success_figure` of a sweep's ``results`` into ``out/success.png`` (atomically,
    as :func:`litebot.evaluate.write_outputs` writes the rest); returns the file."""
    import matplotlib.pyplot as plt

    out = Path(out)
    fig = success_figure(results)
    tmp = out / "success.png.tmp"
    try:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    finally:
        plt.close(fig)
    os.replace(tmp, out / "success.png")
    return out / "success.png"
