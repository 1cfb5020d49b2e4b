"""Figures of an evaluation sweep (thesis 4.2): Figure 4.6's success chart, robustness curves, and
one trial of a finished sweep re-run to draw what its record only counts (the results explorer of
notebook 10).

A sweep's records (``results.json``) keep numbers only: success, cause, errors, match counts,
iterations. The captures, the matches and the error curve behind them would make every record
megabytes, so :func:`replay_trial` runs the picked trial again, with the run's configuration, the
sweep's perturbation and table (``sweep.json``), through the same :func:`litebot.evaluate.trial_record`
the sweep ran, and keeps the :class:`litebot.bot.RunResult`. Trials are seeded, so the re-run
reproduces the record; :attr:`TrialReplay.agrees` says whether it did.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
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


# -- one trial of a finished sweep, re-run ---------------------------------------------------

#: The record's fields a re-run must reproduce for :attr:`TrialReplay.agrees`.
REPLAY_FIELDS = ("success", "cause", "chosen_demo", "status", "iterations", "matches")


@dataclass(frozen=True)
class TrialReplay:
    """One trial of a sweep run again.

    Attributes
    ----------
    run : str
        The run's key in ``sweep.json`` (``"default"``, ``"thesis/orb+gms"``).
    stored : dict
        The trial's record in ``results.json``.
    record : dict
        The re-run's record (:func:`litebot.evaluate.trial_record`'s ``"trial"``).
    result : litebot.bot.RunResult or None
        What LiteBot did: its alignment's iterations (captures, matches, errors). None when it
        crashed or the object fell off the table before the run.
    context : litebot.robot.Observation or None
        The context image of the demonstration it followed.
    """

    run: str
    stored: dict
    record: dict
    result: object
    context: object

    @property
    def agrees(self) -> bool:
        """Whether the re-run reproduced the stored record's :data:`REPLAY_FIELDS`."""
        return all(self.stored.get(k) == self.record.get(k) for k in REPLAY_FIELDS)

    def differences(self) -> dict:
        """``{field: (stored, re-run)}`` of the :data:`REPLAY_FIELDS` that differ."""
        return {k: (self.stored.get(k), self.record.get(k)) for k in REPLAY_FIELDS
                if self.stored.get(k) != self.record.get(k)}


def sweep_runs(out) -> list:
    """``[(run key, run), ...]`` of the sweep in folder ``out``: each run of its ``results.json``
    with the key ``sweep.json`` gives it (``"default"``, ``"default/orb+gms"``)."""
    import json

    from ..evaluate import load_results

    out = Path(out)
    keys = json.loads((out / "sweep.json").read_text())["runs"]
    return list(zip(keys, load_results(out)["runs"]))


def trial_choices(out) -> list:
    """``[(label, (run key, trial id)), ...]`` of every trial of the sweep in folder ``out``, for a
    dropdown; the label says the run, the trial and its outcome (``ok`` or its cause)."""
    return [(f"{key} | {t['id']} | {'ok' if t['success'] else t.get('cause') or 'excluded'}",
             (key, t["id"])) for key, run in sweep_runs(out) for t in run["trials"]]


def stored_record(out, run: str, trial_id: str) -> dict:
    """The record of ``trial_id`` in the run ``run`` of the sweep in folder ``out``.

    Raises
    ------
    KeyError
        Naming the (run, trial) pairs the sweep holds.
    """
    for key, r in sweep_runs(out):
        for t in r["trials"] if key == run else ():
            if t["id"] == trial_id:
                return t
    raise KeyError(f"no trial {trial_id!r} in run {run!r}; choose one of "
                   f"{[c[1] for c in trial_choices(out)]}")


class _Keeper:
    """A bot factory that builds :class:`litebot.bot.LiteBot` and keeps the result of its run."""

    def __init__(self):
        self.result = None

    def __call__(self, corpus, config):
        from ..bot import LiteBot

        keeper, bot = self, LiteBot(corpus, config)

        class _Kept:
            def run(self, robot, **kw):
                keeper.result = bot.run(robot, **kw)
                return keeper.result

        return _Kept()


def replay_trial(out, run: str, trial_id: str, demos=None, demo_poses=None,
                 simulator: str = "inline") -> TrialReplay:
    """Run one trial of the sweep in folder ``out`` again and keep what LiteBot did.

    Parameters
    ----------
    out : str or Path
        A folder written by :func:`litebot.evaluate.run_sweep` (``litebot eval --out``): its
        ``sweep.json`` names the suite file, the runs' overrides, the perturbation and table.
    run : str
        The run's key (``"default"``, or ``"default/orb+gms"`` in a sweep of methods).
    trial_id : str
    demos : str or Path, optional
        The corpus the sweep ran on (``results.json`` does not name it); ``data/demos`` when None.
    demo_poses : dict, optional
        :func:`litebot.evaluate.demo_object_poses`, when already computed (some seconds).
    simulator : {"inline", "process"}
        Where the world is built; the sweep's process placement changes no figure but memory.

    Returns
    -------
    TrialReplay
    """
    import json

    from ..evaluate import RunSpec, TrialSettings, demo_object_poses, trial_record
    from ..scenes import load_suite
    from ..sim.perturb import Perturbation
    from ..tutorial import data_dir

    out = Path(out)
    header = json.loads((out / "sweep.json").read_text())
    stored = stored_record(out, run, trial_id)
    preset, _, method = run.partition("/")
    spec = RunSpec(preset, method or None, header["overrides"][header["runs"].index(run)])
    p = header["perturbation"]
    perturbation = Perturbation(p["rgb_noise"], p["depth_noise_m"],
                                None if p["light_direction"] is None else tuple(p["light_direction"]),
                                p["mount_jitter_mm"], p["mount_jitter_deg"], p["seed"])
    demos = str(data_dir("demos") if demos is None else Path(demos).resolve())
    keeper = _Keeper()
    settings = TrialSettings(demos, demo_poses if demo_poses is not None else demo_object_poses(),
                             perturbation, keeper, simulator, header.get("table", "wood"))
    record = trial_record(load_suite(_suite_file(header["suite_file"]))[trial_id], spec, settings)["trial"]
    context = None
    if keeper.result is not None and keeper.result.demo:
        from ..demo import load_corpus
        context = load_corpus(demos)[keeper.result.demo].context
    return TrialReplay(run, stored, record, keeper.result, context)


def _suite_file(name: str) -> Path:
    """The suite file ``sweep.json`` names: as written, or (a relative path written by ``litebot
    eval`` run from the repository's root) relative to the repository."""
    from ..tutorial import data_dir

    path = Path(name)
    if not path.exists() and not path.is_absolute() and (data_dir().parent / path).exists():
        return data_dir().parent / path
    return path


def replay_markdown(replay: TrialReplay) -> str:
    """The trial's record in a few lines of markdown: outcome, cause, errors, counts, and
    whether the re-run agreed with it."""
    from ..evaluate import format_value

    s = replay.stored
    lines = [f"**{replay.run} | {s['id']}**: {'success' if s['success'] else 'failed'}"
             + ("" if s["success"] else f", cause **{s.get('cause')}**"),
             f"d = {format_value(s.get('translation_error_m'), '.4f', ' m')}, "
             f"theta = {format_value(s.get('rotation_error_sym_deg'), '.1f', ' deg')} (symmetry-aware), "
             f"n = {s.get('matches')}, iterations {s.get('iterations')}, demonstration {s.get('chosen_demo')!r}"]
    if s.get("failure"):
        lines.append(f"failure: {s['failure']}")
    if replay.record is not replay.stored:
        lines.append("re-run: " + ("reproduces the record" if replay.agrees
                                    else f"differs from the record: {replay.differences()}"))
    return "  \n".join(lines)


def replay_figure(replay: TrialReplay, figsize=(6.0, 5.0)) -> Figure:
    """What the record only counts: the first live capture beside the followed demonstration's
    context with its matches after every filter (Table 4.2's ``n``), the last capture, and the
    alignment's error per iteration against its threshold.

    Parameters
    ----------
    replay : TrialReplay
    figsize : (float, float)
        Inches; sized for a notebook panel.
    """
    from .matching import draw_match_stages, side_by_side
    from .run import draw_error_curve

    fig = Figure(figsize=figsize)
    grid = fig.add_gridspec(2, 2, height_ratios=(1.0, 1.0))
    top, last, curve = fig.add_subplot(grid[0, :]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[1, 1])
    result = replay.result
    align = None if result is None else result.align
    if align is None or not align.iterations:
        for ax in (top, last, curve):
            ax.axis("off")
        top.set_title(f"nothing aligned: {replay.record.get('failure') or replay.record.get('status')}",
                      fontsize=8)
        return fig
    first = align.iterations[0]
    if first.estimate.matches is not None and len(first.estimate.matches.query) and replay.context is not None:
        draw_match_stages(top, first.live.rgb, replay.context.rgb, first.estimate.matches, legend=False)
        top.set_title(f"first capture | {result.demo}: " + top.get_title(), fontsize=7)
    else:
        top.imshow(side_by_side(first.live.rgb, replay.context.rgb)[0] if replay.context is not None
                   else first.live.rgb)
        top.set_title("first capture: no matches", fontsize=8)
        top.axis("off")
    last.imshow(align.iterations[-1].live.rgb)
    last.set_title(f"capture {len(align.iterations) - 1} ({align.reason[:40]})", fontsize=7)
    last.axis("off")
    draw_error_curve(curve, align, result.config.align.threshold_mm)
    curve.title.set_fontsize(8)
    curve.xaxis.label.set_fontsize(7)
    curve.yaxis.label.set_fontsize(7)
    curve.tick_params(labelsize=7)
    fig.tight_layout()
    return fig
