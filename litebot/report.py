"""Our sweeps beside the thesis's own figures (chapter 4), and the sim-to-real robustness grid (5.5).

:mod:`litebot.evaluate` runs a suite and writes Table 4.2 for *our* runs. This module sets those
results beside what the thesis printed (``data/thesis_results.json``: Table 4.2, Figure 4.6's
success rates, 4.3's memory and time), and sweeps the four sim-to-real knobs of
:mod:`litebot.sim.perturb` one at a time to draw robustness curves. Notebook 10 and
``benchmarks/robustness.py`` are its two callers.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from .evaluate import METHOD_LABELS, cell, format_value, run_label, run_sweep
from .scenes import task_names
from .sim.perturb import Perturbation

THESIS_RESULTS = Path(__file__).resolve().parents[1] / "data" / "thesis_results.json"
#: The row of Table 4.2 the thesis chose (4.2.1) and our ``thesis`` preset runs.
THESIS_METHOD = "orb+gms+filter"
#: The four knobs of 5.5's sim-to-real gap, and how each is drawn on a robustness curve's x axis.
KNOBS = {
    "rgb_noise": "RGB noise sigma (grey levels)",
    "depth_noise": "depth noise sigma (mm)",
    "light": "light tilt from vertical (deg)",
    "mount_jitter": "camera mount error (mm; deg = mm / 10)",
}
#: The grid of ``benchmarks/robustness.py``: each knob at its levels, the others at zero.
#: Light levels are directions towards the light; mount levels are (mm, deg).
DEFAULT_GRID = {
    "rgb_noise": (0.0, 8.0, 16.0),
    "depth_noise": (0.0, 0.002, 0.005),
    "light": ((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (1.0, 0.0, 0.3)),
    "mount_jitter": ((0.0, 0.0), (2.0, 0.2), (5.0, 0.5)),
}
#: One trial of each object: the thesis's live poses of Table 4.1 (``data/README-eval.md``).
TRIAL_1_IDS = ("lego-1", "mug-1", "ball-1", "jenga-1", "domino-1")


# -- the thesis's figures --------------------------------------------------------------------

def thesis_table(path=THESIS_RESULTS) -> dict:
    """The thesis's own figures (``data/thesis_results.json``), each with its ``source``.

    Keys: ``table_4_2`` (``methods`` -> ``{label, per_task, success_rate}``), ``table_4_1``,
    ``success_rate_50`` (4.2.1), ``memory`` and ``time`` (4.3), ``dinobot_success_rate``.

    Examples
    --------
    >>> t = thesis_table()
    >>> t["memory"]["peak_rss_mib_fixed_demo"], t["time"]["align_seconds_mean"]
    (874, 6.11)
    >>> round(t["table_4_2"]["methods"]["orb+gms+filter"]["success_rate"], 2)
    0.76
    """
    return json.loads(Path(path).read_text())


def thesis_as_results(thesis: Optional[dict] = None, methods: Optional[Sequence[str]] = None) -> dict:
    """Table 4.2 shaped like ``results.json`` (runs with ``summary.per_task``), so the tools
    that draw our sweeps (:func:`litebot.viz.evaluate.success_figure`) draw the thesis's too.

    Parameters
    ----------
    thesis : dict, optional
        :func:`thesis_table`; read from disk when None.
    methods : sequence of str, optional
        Keys of :data:`litebot.evaluate.METHODS`; all eight rows when None.
    """
    thesis = thesis or thesis_table()
    rows = thesis["table_4_2"]["methods"]
    runs = [{"preset": "thesis (Table 4.2)", "method": m,
             "summary": {"per_task": rows[m]["per_task"], "success_rate": rows[m]["success_rate"]}}
            for m in (methods or rows)]
    return {"suite": "thesis Table 4.2", "runs": runs}


def comparison_rows(results: dict, thesis: Optional[dict] = None,
                    methods: Sequence[str] = (THESIS_METHOD,)) -> Tuple[List[str], list]:
    """Our runs' rows and the thesis's, in Table 4.2's layout.

    Returns
    -------
    tasks : list of str
        The objects our sweep ran, in the thesis's order: one column each.
    rows : list of (str, list of dict or None)
        ``(label, cells)``; a cell holds ``translation_error_m``, ``rotation_error_deg``,
        ``matches`` and ``success_rate``, or is None where a run has no trial of that object.
    """
    thesis = thesis or thesis_table()
    runs = results["runs"]
    tasks = [t for t in task_names() if any(t in r["summary"]["per_task"] for r in runs)]
    rows = [(f"ours, {run_label(r, runs)}" if len({x['preset'] for x in runs}) > 1
             else f"ours, {r['preset']}: {METHOD_LABELS.get(r['method'], r['method'])}",
             [r["summary"]["per_task"].get(t) for t in tasks]) for r in runs]
    table = thesis["table_4_2"]["methods"]
    rows += [(f"thesis, {table[m]['label']}", [table[m]["per_task"].get(t) for t in tasks]) for m in methods]
    return tasks, rows


def comparison_markdown(results: dict, thesis: Optional[dict] = None,
                        methods: Sequence[str] = (THESIS_METHOD,)) -> str:
    """Table 4.2 with our runs above the thesis's rows: one column per object, cells d, θ, n, s.

    The thesis's rows are over its 5 poses per object; ours over the trials the sweep ran (each
    run's ``per_task[...]["trials"]``), so a slice is not a like-for-like comparison.
    """
    tasks, rows = comparison_rows(results, thesis, methods)
    lines = ["| | " + " | ".join(t.capitalize() for t in tasks) + " |", "|---|" + "---|" * len(tasks)]
    lines += ["| " + label + " | " + " | ".join(cell(c) for c in cells) + " |" for label, cells in rows]
    return "\n".join(lines) + "\n"


def success_comparison(results: dict, thesis: Optional[dict] = None,
                       methods: Sequence[str] = (THESIS_METHOD,)) -> Dict[str, Dict[str, float]]:
    """Figure 4.6's numbers beside ours: ``{row label: {object: success rate in [0, 1]}}``."""
    tasks, rows = comparison_rows(results, thesis, methods)
    return {label: {t: c["success_rate"] for t, c in zip(tasks, cells) if c} for label, cells in rows}


@dataclass(frozen=True)
class ResourceRow:
    """One line of the 4.3 comparison: a run's figure against the thesis's."""

    run: str
    peak_rss_mib: float
    run_rss_increase_mib: float
    align_seconds_mean: float
    thesis_peak_rss_mib: float
    thesis_align_seconds_mean: float
    simulator_peak_rss_mib: float = float("nan")

    @property
    def total_peak_rss_mib(self) -> float:
        """LiteBot's and the simulator's peaks together: what the thesis's one process held."""
        return self.peak_rss_mib + (0.0 if math.isnan(self.simulator_peak_rss_mib)
                                    else self.simulator_peak_rss_mib)


def resources_comparison(results: dict, thesis: Optional[dict] = None) -> List[ResourceRow]:
    """Memory and time (4.3) of each run beside the thesis's.

    A run with ``retrieval="fixed"`` (the thesis preset without ViT weights) is set against 4.3's
    874 MiB (demonstration named by hand); any other against 6.58 GiB (the peak with the ViT). The
    thesis's figures include the simulator, which ran in its one process; our sweeps run the
    simulator in a process of its own by default, so ``peak_rss_mib`` is LiteBot's process alone,
    ``simulator_peak_rss_mib`` the simulator's, and the sum (:attr:`ResourceRow.total_peak_rss_mib`)
    the like-for-like figure. Time: 4.3's 6.11 s mean from live image to aligned.
    """
    thesis = thesis or thesis_table()
    mem, secs = thesis["memory"], thesis["time"]["align_seconds_mean"]
    rows = []
    for r in results["runs"]:
        fixed = r.get("config", {}).get("retrieval") == "fixed"
        s = r["summary"]
        rows.append(ResourceRow(run_label(r, results["runs"]), s["peak_rss_mib"], s["run_rss_increase_mib"],
                                s["align_seconds_mean"],
                                mem["peak_rss_mib_fixed_demo"] if fixed else 1024 * mem["peak_rss_gib_with_vit"],
                                secs, s.get("simulator_peak_rss_mib", float("nan"))))
    return rows


def resources_markdown(rows: Sequence[ResourceRow]) -> str:
    """The 4.3 comparison as a markdown table."""
    def mib(x):
        return format_value(x, ".0f")

    lines = ["| run | LiteBot's process, peak RSS (MiB) | run's own (MiB) | simulator's process (MiB) "
             "| both (MiB) | thesis peak, both (MiB) | live to aligned, mean (s) | thesis (s) |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r.run} | {mib(r.peak_rss_mib)} | +{mib(r.run_rss_increase_mib)} "
              f"| {mib(r.simulator_peak_rss_mib)} | {mib(r.total_peak_rss_mib)} "
              f"| {r.thesis_peak_rss_mib:.0f} | {r.align_seconds_mean:.2f} "
              f"| {r.thesis_align_seconds_mean:.2f} |" for r in rows]
    return "\n".join(lines) + "\n"


# -- robustness (5.5) ------------------------------------------------------------------------

def perturbation_for(knob: str, level, seed: int = 0) -> Perturbation:
    """The :class:`Perturbation` with one knob at ``level`` and the others at zero.

    ``rgb_noise``: sigma in grey levels; ``depth_noise``: sigma in metres; ``light``: a direction
    towards the light (3 numbers); ``mount_jitter``: ``(mm, deg)``.
    """
    if knob == "rgb_noise":
        return Perturbation(rgb_noise=float(level), seed=seed)
    if knob == "depth_noise":
        return Perturbation(depth_noise=float(level), seed=seed)
    if knob == "light":
        return Perturbation(light=tuple(float(x) for x in level), seed=seed)
    if knob == "mount_jitter":
        mm, deg = level
        return Perturbation(mount_mm=float(mm), mount_deg=float(deg), seed=seed)
    raise ValueError(f"unknown knob {knob!r}; the knobs are {list(KNOBS)}")


def knob_x(knob: str, level) -> float:
    """Where a level sits on its curve's x axis (the units of :data:`KNOBS`).

    Examples
    --------
    >>> knob_x("depth_noise", 0.002), knob_x("light", (1, 0, 1)), knob_x("mount_jitter", (5, 0.5))
    (2.0, 45.0, 5.0)
    """
    if knob == "depth_noise":
        return 1000.0 * float(level)
    if knob == "light":
        x, y, z = (float(v) for v in level)
        return round(math.degrees(math.atan2(math.hypot(x, y), z)), 6)
    if knob == "mount_jitter":
        return float(level[0])
    return float(level)


@dataclass(frozen=True)
class RobustnessPoint:
    """One level of one knob, over the trials of the sweep."""

    knob: str
    level: object
    x: float
    successes: int
    trials: int
    success_rate: float
    translation_error_m: float
    rotation_error_deg: float
    rotation_error_sym_deg: float
    out: str


def _point(knob, level, results: dict, preset: str, out) -> RobustnessPoint:
    run = next(r for r in results["runs"] if r["preset"] == preset)
    s, trials = run["summary"], run["trials"]
    finite = lambda key: [t[key] for t in trials if t.get(key) is not None and math.isfinite(t[key])]  # noqa: E731
    mean = lambda v: sum(v) / len(v) if v else float("nan")  # noqa: E731
    return RobustnessPoint(knob, level, knob_x(knob, level), s["successes"], s["trials"], s["success_rate"],
                           mean(finite("translation_error_m")), mean(finite("rotation_error_deg")),
                           mean(finite("rotation_error_sym_deg")), str(out))


def robustness_sweep(suite_path, out, grid: Optional[dict] = None, preset: str = "default",
                     limit: Optional[int] = None, jobs: int = 1, seed: int = 0,
                     overrides: Optional[dict] = None, demo_poses=None, demos="data/demos",
                     baseline: Optional[dict] = None, force: bool = True,
                     progress: bool = False) -> Dict[str, List[RobustnessPoint]]:
    """Sweep each sim-to-real knob of 5.5 over its levels, the other knobs at zero.

    Each distinct :class:`Perturbation` runs once (:func:`litebot.evaluate.run_sweep` into
    ``out/<knob>-<i>``); the unperturbed one, level zero of several knobs, is shared.

    Parameters
    ----------
    suite_path : str or Path
        The trials (e.g. :func:`write_subsuite` of :data:`TRIAL_1_IDS`).
    out : str or Path
        Folder of the sweeps.
    grid : dict of str -> sequence, optional
        Knob -> levels (see :func:`perturbation_for`); :data:`DEFAULT_GRID` when None.
    preset, limit, jobs, overrides, demo_poses, demos, progress
        As :func:`litebot.evaluate.run_sweep`.
    baseline : dict, optional
        A ``results.json`` of the unperturbed sweep of the same trials and preset, to reuse.
    force : bool
        Overwrite earlier sweeps in ``out`` (default); False resumes them.

    Returns
    -------
    dict of str -> list of RobustnessPoint
        Per knob, its points in the grid's order.
    """
    grid = DEFAULT_GRID if grid is None else grid
    out = Path(out)
    done: Dict[Perturbation, Tuple[dict, str]] = {}
    if baseline is not None:
        done[Perturbation(seed=seed)] = (baseline, "(baseline)")
    curves = {}
    for knob, levels in grid.items():
        curves[knob] = []
        for i, level in enumerate(levels):
            p = perturbation_for(knob, level, seed)
            if p not in done:
                folder = out / f"{knob}-{i}"
                done[p] = (run_sweep(suite_path, folder, presets=(preset,), jobs=jobs, limit=limit,
                                     perturbation=p, overrides=overrides, demo_poses=demo_poses,
                                     demos=demos, force=force, resume=not force, progress=progress),
                           str(folder))
            results, folder = done[p]
            curves[knob].append(_point(knob, level, results, preset, folder))
    return curves


def robustness_curves(points: Dict[str, List[RobustnessPoint]]) -> Dict[str, List[Tuple[float, float]]]:
    """``{knob: [(x, success rate), ...]}`` for :func:`litebot.viz.evaluate.robustness_figure`."""
    return {k: [(p.x, p.success_rate) for p in pts] for k, pts in points.items()}


def robustness_markdown(points: Dict[str, List[RobustnessPoint]]) -> str:
    """The robustness grid as a markdown table: knob, level, successes, mean d, θ and θ with the
    objects' symmetries ignored (:mod:`litebot.metrics`: a lego turned 90 degrees is grasped)."""
    lines = ["| knob | level | x | success | d (m) | θ (deg) | θ sym (deg) |", "|---|---|---|---|---|---|---|"]
    for knob, pts in points.items():
        for p in pts:
            lines.append(f"| {knob} | {p.level} | {p.x:g} | {p.successes}/{p.trials} ({100 * p.success_rate:.0f} %) "
                         f"| {p.translation_error_m:.4f} | {p.rotation_error_deg:.1f} | {p.rotation_error_sym_deg:.1f} |")
    return "\n".join(lines) + "\n"


def write_subsuite(suite_path, ids: Sequence[str], path, name: Optional[str] = None) -> Path:
    """Write a suite holding only the trials ``ids`` of ``suite_path`` (in that order) to ``path``.

    Raises
    ------
    KeyError
        Naming the ids the suite does not hold.
    """
    suite = json.loads(Path(suite_path).read_text())
    by_id = {t["id"]: t for t in suite["trials"]}
    missing = [i for i in ids if i not in by_id]
    if missing:
        raise KeyError(f"{suite_path} has no trials {missing}")
    path = Path(path)
    path.write_text(json.dumps({"name": name or f"{suite['name']}[{','.join(ids)}]",
                                "trials": [by_id[i] for i in ids]}, indent=1))
    return path


def occlusion_markdown(rows: Sequence[dict], covers: float = 0.10) -> str:
    """The held object against the camera's mount (thesis 5.1): one row per mount of
    ``benchmarks/occlusion.py``'s rows (``data/results/occlusion.json``), the held object's
    share of the second stage's view, how often it covered more than ``covers`` of it or
    blocked it, each stage's success and the whole task's, each stage's alignment median."""
    lines = [f"| camera mount (m further up the wrist) | second-stage views | held object's share "
             f"of the image, mean / max | views it covers > {covers:.0%} | blocked | stage 1 | "
             f"stage 2 | whole task | align median per stage |",
             "|---:|---:|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        stages = " | ".join(f"{100 * v:.0f} %" for v in r["stage_success"])
        align = ", ".join(f"{v:.2f} s" for v in r["stage_align_median_s"])
        lines.append(f"| {r['mount_m']:g} | {r['second_views']} | {100 * r['held_share_mean']:.1f} / "
                     f"{100 * r['held_share_max']:.1f} % | {r['covered']} | {r['blocked']} | "
                     f"{stages} | {100 * r['success']:.0f} % ({r['trials']} trials) | {align} |")
    return "\n".join(lines)
