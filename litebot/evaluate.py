"""Evaluation (thesis chapter 4): run LiteBot on a suite of trials and tabulate it as Table 4.2.

A sweep runs every trial of a suite (:mod:`litebot.scenes`) in a fresh simulated world, once per
*run*: a preset of :mod:`litebot.bot`, optionally with one of the eight keypoint methods of
Table 4.2 put into its :class:`~litebot.estimate.EstimateConfig`. For each trial it records

- whether the task succeeded (:func:`litebot.sim.tasks.check`, ground truth), and if not, why
  (:func:`failure_cause`: one of :data:`CAUSES`, counted per run and task in the summary's
  ``failures`` and ``table.md``'s breakdown; ``unreachable`` also on its own);
- the pose error of the estimated offset (4.1.1, 4.2: ``d`` and ``theta``): the offset applied to
  the demonstration object's true pose, ``X_est = offset @ X_WO_demo``, against the live object's
  true pose ``X_WO_live``; with the symmetry-aware rotation error of :mod:`litebot.metrics`. The
  demonstration object's pose comes from building the demonstrations' scenes
  (``data/suites/demos.json``): simulator side, as evaluation may;
- the keypoint matches ``n``, the alignment iterations, the time from live capture to aligned
  (4.3: 6.11 s in the thesis) and memory (4.3: peak RSS): LiteBot's process and, apart, the
  simulator's. By default each trial's world runs in a process of its own
  (:class:`litebot.sim.process.WorldProcess`), as a real arm's driver would, so LiteBot's figure
  is LiteBot's; ``simulator="inline"`` builds the world in the worker, as the thesis did, and
  its figure is then the sum of both.

Trials run in parallel with joblib, each in its own process and its own PyBullet world; results
do not depend on the number of processes. Each finished trial is appended to
``DIR/partial.jsonl`` at once, so an interrupted sweep keeps what it finished and ``resume=True``
completes it. ``results.json``, ``table.md`` and ``table.csv`` are written at the end.
``litebot eval`` (:mod:`litebot.cli`) is the command-line face, which draws ``success.png`` too
(:mod:`litebot.viz.evaluate`): this module draws nothing.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import time
import traceback
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np
from joblib import Parallel, delayed, parallel_config

from . import __version__
from .jsonio import to_jsonable
from .metrics import OBJECT_SYMMETRY, pose_error
from .scenes import Suite, Trial, load_suite, registered_scenes, task_names, task_objects
from .settings import with_setting
from .sim import SIMULATORS
from .sim.perturb import Perturbation
from .resources import RssSampler as _RssSampler
from .resources import peak_rss_mib as _peak_rss_mib
from .resources import reset_peak_rss

#: The eight rows of Table 4.2: detector, GMS, the thesis's outlier filter (3.7).
METHODS = {
    "sift": dict(method="sift", use_gms=False, use_outlier_filter=False),
    "sift+filter": dict(method="sift", use_gms=False, use_outlier_filter=True),
    "sift+gms": dict(method="sift", use_gms=True, use_outlier_filter=False),
    "sift+gms+filter": dict(method="sift", use_gms=True, use_outlier_filter=True),
    "orb": dict(method="orb", use_gms=False, use_outlier_filter=False),
    "orb+filter": dict(method="orb", use_gms=False, use_outlier_filter=True),
    "orb+gms": dict(method="orb", use_gms=True, use_outlier_filter=False),
    "orb+gms+filter": dict(method="orb", use_gms=True, use_outlier_filter=True),
}
#: How Table 4.2 names its rows.
METHOD_LABELS = {
    "sift": "SIFT", "sift+filter": "SIFT + filtering", "sift+gms": "SIFT + GMS",
    "sift+gms+filter": "SIFT + GMS + filtering", "orb": "ORB", "orb+filter": "ORB + filtering",
    "orb+gms": "ORB + GMS", "orb+gms+filter": "ORB + GMS + filtering",
}
BACKENDS = ("loky", "dask")
FELL_OFF = "object fell off the table while settling"
DEMO_SUITE = Path(__file__).resolve().parents[1] / "data" / "suites" / "demos.json"
TRIAL_FIELDS = ("id", "task", "chosen_demo", "success", "translation_error_m", "rotation_error_deg",
                "rotation_error_sym_deg", "matches", "iterations", "align_seconds", "total_seconds",
                "failure", "status", "converged", "chosen_task", "held_start", "held_end", "cause",
                "stages")
#: Why a trial failed (:func:`failure_cause`), in order of precedence: the first that applies.
CAUSES = ("crashed", "wrong_demo", "unreachable", "not_converged", "wrong_pose", "grasp_missed",
          "dropped", "other")
#: Beyond either, a converged alignment counts as converged to the wrong pose. A judgement, not a
#: measurement: 2 cm is about half the free play the open gripper (8 cm between the fingers)
#: leaves around the 3-5 cm objects it grasps, and less than the 5 cm run-up of the scripted
#: domino push (tasks.scripted_solution); 15 degrees (symmetry-aware) turns a finger's contact
#: on a 5-8 cm block by ~1-2 cm, the same order. Below both, the estimate is unlikely to be what
#: failed, and the grasp or the push is looked at instead.
WRONG_POSE_M, WRONG_POSE_DEG = 0.02, 15.0
# fields that may differ between two identical sweeps: wall time and memory
TIMING_FIELDS = ("align_seconds", "total_seconds")


class EvalError(ValueError):
    """A sweep that cannot start: unknown preset or method, an occupied output folder, ..."""


# -- runs: a preset, perhaps with a Table 4.2 method ----------------------------------------

@dataclass(frozen=True)
class RunSpec:
    """One row of the table: a preset of ``litebot.bot`` and optionally a Table 4.2 method.

    Attributes
    ----------
    preset : str
        A key of ``litebot.bot.PRESETS``.
    method : str or None
        A key of :data:`METHODS`, or None to keep the preset's own keypoint method.
    overrides : dict
        Config fields to replace, e.g. ``{"image_size": 256}``; ``"estimate.<field>"`` reaches
        into the :class:`~litebot.estimate.EstimateConfig`, ``"align.<field>"`` into the
        :class:`~litebot.align.AlignConfig`.
    """

    preset: str
    method: Optional[str] = None
    overrides: dict = field(default_factory=dict)

    @property
    def key(self) -> str:
        return self.preset if self.method is None else f"{self.preset}/{self.method}"


def _bot():
    from . import bot  # imported late: it pulls in the whole pipeline
    return bot


def method_name(estimate) -> str:
    """The Table 4.2 name of an EstimateConfig's keypoint method, e.g. ``"orb+gms+filter"``."""
    return estimate.method + ("+gms" if estimate.use_gms else "") + ("+filter" if estimate.use_outlier_filter else "")


def with_method(estimate, method: str):
    """``estimate`` with a Table 4.2 method: detector, GMS and outlier filter replaced.

    The detector's parameters that the other detector has too (``nfeatures``) are kept; the rest
    of ``features`` is dropped, since ORB's and SIFT's parameters differ.
    """
    from .keypoints import DEFAULTS
    if method not in METHODS:
        raise EvalError(f"unknown method {method!r}; the methods of Table 4.2 are {list(METHODS)}")
    spec = METHODS[method]
    features = estimate.features
    if spec["method"] != estimate.method:
        features = {k: v for k, v in features.items() if k in DEFAULTS[spec["method"]]}
    return replace(estimate, features=features, **spec)


def check_runs(runs: Sequence[RunSpec]) -> None:
    """Raise :class:`EvalError` naming the known presets or methods if any run names another."""
    presets = _bot().PRESETS
    for run in runs:
        if run.preset not in presets:
            raise EvalError(f"unknown preset {run.preset!r}; known presets are {sorted(presets)}")
        if run.method is not None and run.method not in METHODS:
            raise EvalError(f"unknown method {run.method!r}; the methods of Table 4.2 are {list(METHODS)}")
    keys = [r.key for r in runs]
    if len(set(keys)) != len(keys):
        raise EvalError(f"a run is named twice in {keys}")


def make_config(run: RunSpec):
    """The ``litebot.bot.Config`` of a run: its preset, its method, then its overrides.

    Each override is a dotted setting (:func:`litebot.settings.with_setting`): ``"image_size"``,
    ``"align.threshold_mm"``, ``"estimate.gms.threshold_factor"``. The ``estimate.`` ones apply
    after ``run.method`` has set the estimate's detector.

    Raises
    ------
    litebot.settings.SettingError
        A :class:`KeyError`, for an override naming no setting, with the fields there are.
    """
    config = _bot().preset(run.preset)
    later = {k: v for k, v in run.overrides.items() if k.startswith("estimate.")}
    for name, value in run.overrides.items():
        if name not in later:
            config = with_setting(config, name, value)
    if run.method is not None:
        config = replace(config, estimate=with_method(config.estimate, run.method))
    for name, value in later.items():
        config = with_setting(config, name, value)
    return config


def config_json(config) -> dict:
    to_json = getattr(config, "to_json", None)
    return to_jsonable(to_json() if callable(to_json) else config)


# -- one trial, inside a worker --------------------------------------------------------------

def _real_bot(corpus, config):
    return _bot().LiteBot(corpus, config)


def _load_corpus(demos: str, segmentation: bool = True):
    from .demo import load_corpus
    return load_corpus(demos, segmentation)


def _read_result(result) -> dict:
    """The figures a trial needs from a ``litebot.bot.RunResult``.

    ``matches`` is Table 4.2's ``n``: the matches that survive every filter between the
    demonstration and the first live capture (from the demonstration's start pose, where the
    thesis's one-pass loop measured them).
    """
    iterations = list(result.align.iterations) if result.align is not None else []
    matches = 0
    if iterations and iterations[0].estimate.matches is not None:
        matches = len(iterations[0].estimate.matches)
    align_s = result.timings.get("align_seconds")
    return {"chosen_demo": result.demo or "", "offset": result.offset, "matches": matches,
            "iterations": len(iterations),
            "align_seconds": float("nan") if align_s is None else float(align_s),
            "failure": None if result else f"{result.status}: {result.message}",
            "status": result.status,
            "converged": None if result.align is None else bool(result.align.converged),
            "stages": [{"status": st.status,
                        "held_share": None if st.view is None else float(st.view.near_share),
                        "iterations": None if st.align is None else len(st.align.iterations),
                        "converged": None if st.align is None else bool(st.align.converged),
                        "align_seconds": (None if st.align is None
                                          else float(st.align.align_seconds))}
                       for st in getattr(result, "stages", ())]}


def failure_cause(record: dict) -> Optional[str]:
    """Why a trial failed: one of :data:`CAUSES`, or None for a success (or an excluded trial).

    Reads the record's ``success``, ``failure``, ``status``, ``task``, ``chosen_task``,
    ``converged``, the pose errors and ``held_start`` / ``held_end``. The first cause that applies
    wins, in the order of :data:`CAUSES`: a crash says nothing reliable about the rest; the wrong
    demonstration makes every later figure meaningless; ``unreachable`` (status ``unreachable``:
    a keyframe refused before anything moved, or ``execute_failed``: one refused on the way) is
    what the robot itself reported; an alignment that failed or stopped unconverged, or a later
    stage whose view showed nothing to align to (``not_converged``) comes before a converged one whose pose error is beyond
    :data:`WRONG_POSE_M` or :data:`WRONG_POSE_DEG` (``wrong_pose``). A pick task that got that
    far failed at the grasp: ``grasp_missed`` when the object was not between the fingers as the
    check's hold began, ``dropped`` when it was and the check failed all the same (let go during
    the hold, or held but not lifted the 10 cm).
    Anything else is ``other`` (e.g. a domino push on the right pose that left one standing).

    So an ``unreachable`` count may hold runs whose wrong estimate pushed the keyframes out of
    reach; the record's pose errors tell those apart.

    Parameters
    ----------
    record : dict
        One trial of results.json (:data:`TRIAL_FIELDS`).

    Examples
    --------
    >>> failure_cause({"success": False, "status": "unreachable", "task": "mug", "chosen_task": "mug"})
    'unreachable'
    >>> failure_cause({"success": True}) is None
    True
    """
    if record.get("success") or record.get("failure") == FELL_OFF:
        return None
    status = record.get("status")
    if status == "crashed":
        return "crashed"
    chosen = record.get("chosen_task")
    if chosen and chosen != record.get("task"):
        return "wrong_demo"
    if status in ("unreachable", "execute_failed"):
        return "unreachable"
    if status in ("align_failed", "view_blocked", "view_empty") or record.get("converged") is False:
        return "not_converged"
    d, theta = record.get("translation_error_m"), record.get("rotation_error_sym_deg")
    if (_finite(d) and d > WRONG_POSE_M) or (_finite(theta) and theta > WRONG_POSE_DEG):
        return "wrong_pose"
    if record.get("held_start") is False:
        return "grasp_missed"
    if record.get("held_start"):
        return "dropped"
    return "other"


def failure_breakdown(records: Sequence[dict]) -> Dict[str, int]:
    """How many trials failed of each cause, ``{cause: count}`` over every :data:`CAUSES`
    (zeros included, in that order); successes and excluded trials are not counted."""
    counts = dict.fromkeys(CAUSES, 0)
    for r in records:
        cause = r.get("cause") or failure_cause(r)
        if cause is not None:
            counts[cause] += 1
    return counts


def _errors(offset, name: str, X_WO_demo, X_WO_live) -> dict:
    """The errors of ``offset`` on the object ``name`` (its symmetry: ``OBJECT_SYMMETRY``)."""
    err = pose_error(offset @ X_WO_demo, X_WO_live, OBJECT_SYMMETRY.get(name, "none"))
    return {"translation_error_m": err.translation_m, "rotation_error_deg": err.rotation_deg,
            "rotation_error_sym_deg": err.symmetric_rotation_deg}


def _world_class(simulator: str):
    from .sim import world_class
    try:
        return world_class(simulator)
    except ValueError as e:
        raise EvalError(str(e)) from None


@dataclass(frozen=True)
class TrialSettings:
    """What every trial of a sweep shares: what :func:`run_sweep` ships to its workers.

    Parameters
    ----------
    demos : str
        The demonstration corpus's folder (``litebot.demo.load_corpus``), as the worker sees it.
    demo_poses : dict of str -> ndarray of shape (4, 4)
        True pose X_WO of each demonstration's object (:func:`demo_object_poses`), metres.
    perturbation : Perturbation
        Sim-to-real knobs (:mod:`litebot.sim.perturb`).
    bot_factory : callable, optional
        ``bot_factory(corpus, config)`` returns an object with ``run(robot)``; defaults to
        ``litebot.bot.LiteBot``. It must be picklable for workers.
    simulator : {"process", "inline"}
        Build the world in a child process (:class:`~litebot.sim.process.WorldProcess`) or in
        this one (:class:`~litebot.sim.World`).
    table : {"wood", "grey"}
        The table's look (``World(table=...)``): its wood texture, or flat grey as in the
        thesis's images.
    """

    demos: str
    demo_poses: Dict[str, np.ndarray]
    perturbation: Perturbation = Perturbation()
    bot_factory: Optional[Callable] = None
    simulator: str = "process"
    table: str = "wood"


def run_trial(trial: Trial, run: RunSpec, demos: str, demo_poses: Dict[str, np.ndarray],
              perturbation: Perturbation = Perturbation(),
              bot_factory: Optional[Callable] = None, simulator: str = "process",
              table: str = "wood") -> dict:
    """Run one trial in a fresh world and return its record: :func:`trial_record` with the
    :class:`TrialSettings` built from the arguments (this positional form is kept for
    ``benchmarks/align.py --ab``, which runs it against older commits too)."""
    return trial_record(trial, run, TrialSettings(demos, demo_poses, perturbation, bot_factory,
                                                  simulator, table))


def trial_record(trial: Trial, run: RunSpec, settings: TrialSettings) -> dict:
    """Run one trial in a fresh world and return its record.

    Never raises for the trial's own sake: a crash is a failure whose message names the error.

    Parameters
    ----------
    trial : Trial
    run : RunSpec
        The preset, method and overrides of the bot's config.
    settings : TrialSettings
        The corpus, the demonstrations' object poses, the perturbation, the bot factory, the
        simulator's placement and the table.

    Returns
    -------
    dict
        ``{"trial": {...the fields of results.json...}, "peak_rss_mib": float (this process),
        "rss_increase_mib": float, "simulator_peak_rss_mib": float (the world's process; NaN
        inline), "excluded": bool, "traceback": str or None}``.
    """
    world_class = _world_class(settings.simulator)
    t0 = time.perf_counter()
    record = {k: None for k in TRIAL_FIELDS}
    record.update(id=trial.id, task=trial.task, chosen_demo="", success=False, matches=0,
                  iterations=0, align_seconds=float("nan"))
    out = {"trial": record, "excluded": False, "traceback": None}
    config = make_config(run)
    # the segmentation images (4 MiB a context at 1024 px) only for the preset that reads them
    corpus = _load_corpus(settings.demos, config.needs_segmentation)
    world = None
    # the worker's peak from here on: a worker that ran another preset's trials (the thesis
    # preset's 10,000 keypoints a side) must not lend this trial its high-water mark
    reset_peak_rss()
    with _RssSampler() as rss:
        try:
            world = world_class.from_trial(trial, image_size=getattr(config, "image_size", 512),
                                           renderer=getattr(config, "renderer", "auto"),
                                           light_direction=settings.perturbation.light,
                                           table=settings.table,
                                           segmentation=getattr(config, "needs_segmentation", True),
                                           # no pictures: only the wrist looks, and it
                                           # never sees links 3-7 (litebot.sim.urdfs)
                                           arm_visuals=False,
                                           camera_up_m=getattr(config, "camera_up_m", 0.0))
            if not all(world.settle_report.get(name, {}).get("on_table", True)
                       for name in task_objects(trial.task)):
                record["failure"] = FELL_OFF
                out["excluded"] = True
            else:
                _run_in_world(world, trial, config, corpus, settings, out)
        except Exception as e:
            record["failure"] = f"{type(e).__name__}: {e}"
            record["status"] = "crashed"
            out["traceback"] = traceback.format_exc()
        finally:
            if world is not None:
                world.close()
    record["total_seconds"] = time.perf_counter() - t0
    record["cause"] = failure_cause(record)
    sim_peak = getattr(world, "simulator_peak_rss_mib", None)
    out.update(peak_rss_mib=_peak_rss_mib(), rss_increase_mib=max(0.0, rss.peak - rss.baseline),
               simulator_peak_rss_mib=float("nan") if sim_peak is None else sim_peak)
    return to_jsonable(out)


def _run_bot(corpus, config, robot, task: str, factory) -> tuple:
    """The bot's run on ``robot``, read (:func:`_read_result`), and the traceback of a crash."""
    try:
        # the thesis's own memory test (4.3) named the right demonstration by hand
        named = (next((d.name for d in corpus if d.task == task), None)
                 if config.retrieval == "fixed" and not config.fixed_demo else None)
        bot = factory(corpus, config)
        result = bot.run(robot, demo=named) if named else bot.run(robot)
        return _read_result(result), None
    except Exception as e:  # the thesis's rule (4.2): a robot that cannot go on did not move
        return ({"chosen_demo": "", "offset": None, "matches": 0, "iterations": 0,
                 "align_seconds": float("nan"), "failure": f"{type(e).__name__}: {e}",
                 "status": "crashed", "converged": None, "stages": []}, traceback.format_exc())


def _run_in_world(world, trial: Trial, config, corpus, settings: TrialSettings, out: dict) -> None:
    """Run the bot in a world whose object stands on the table; fill ``out["trial"]``."""
    from .sim.perturb import PerturbedRobot

    record, perturbation = out["trial"], settings.perturbation
    picked = task_objects(trial.task)[0]  # a two-object task's first stage aligns to it
    X_WO_live = world.object_pose(picked)
    robot = PerturbedRobot(world, perturbation, trial.id) if perturbation.touches_camera else world
    got, out["traceback"] = _run_bot(corpus, config, robot, trial.task,
                                     settings.bot_factory or _real_bot)
    chosen_task = next((d.task for d in corpus if d.name == got["chosen_demo"]), None)
    offset = got["offset"] if got["offset"] is not None else np.eye(4)
    record.update({k: got.get(k) for k in ("chosen_demo", "matches", "iterations",
                                            "align_seconds", "status", "converged")})
    record["chosen_task"] = chosen_task
    record.update(_errors(offset, picked, settings.demo_poses[chosen_task or trial.task],
                          X_WO_live))
    if out["traceback"] is None:
        outcome = world.check(trial.task)
        record["stages"] = stage_records(got.get("stages") or [], bool(outcome),
                                         _moved_m(world, picked, X_WO_live), len(task_objects(trial.task)))
        record["success"] = bool(outcome)
        record["held_start"] = outcome.details.get("held_start")
        record["held_end"] = outcome.details.get("held")
        record["failure"] = None if outcome else (outcome.message if not got["failure"]
                                                  else f"{got['failure']}; {outcome.message}")
    else:
        record["failure"] = got["failure"]


#: A two-object task's first stage succeeded when its object left where it rested by this much
#: (metres): it was picked and carried (the second stage's success is the task's own check).
CARRIED_M = 0.05


def _moved_m(world, name: str, X_WO_before: np.ndarray) -> float:
    """How far object ``name`` stands from where it stood before the run, metres (ground truth:
    the simulator's side of evaluation)."""
    return float(np.linalg.norm(world.object_pose(name)[:3, 3] - np.asarray(X_WO_before)[:3, 3]))


def stage_records(stages: Sequence[dict], success: bool, moved_m: float, n_stages: int) -> list:
    """Each stage of a trial with its ground-truth ``success``: the whole task's for the last
    stage; for an earlier one (a two-object task's pick) whether its object was carried
    :data:`CARRIED_M` or more from where it rested, or the task succeeded. A stage the run
    never reached is recorded with status ``"not_reached"`` and no success.

    Parameters
    ----------
    stages : list of dict
        The run's, as :func:`_read_result` reads them (``status``, ``iterations``, ...).
    success : bool
        The task's check.
    moved_m : float
        How far the first stage's object moved, metres.
    n_stages : int
        The task's stages (its objects).
    """
    out = []
    for i in range(n_stages):
        st = dict(stages[i]) if i < len(stages) else {"status": "not_reached", "held_share": None,
                                                       "iterations": None, "converged": None,
                                                       "align_seconds": None}
        if i == n_stages - 1:
            st["success"] = bool(success)
        else:
            st["success"] = bool(success or moved_m >= CARRIED_M)
        out.append(st)
    return out


def demo_object_poses(demo_suite=DEMO_SUITE, tasks=None,
                      simulator: str = "process") -> Dict[str, np.ndarray]:
    """True pose X_WO of each demonstration's object (a two-object task's first, which its first
    stage aligns to), from building its scene once (in a child process by default, so that a
    ``--jobs 1`` sweep's own process never holds a world). ``tasks``: every task
    (:func:`litebot.scenes.task_names`) by default; a registered task's scene is its own
    (:func:`litebot.sim.tasks.register_task`)."""
    world_class = _world_class(simulator)
    tasks = task_names() if tasks is None else tasks
    suite = load_suite(demo_suite)
    poses = {}
    for trial in list(suite) + list(registered_scenes().values()):
        if trial.task in tasks and trial.task not in poses:
            with world_class.from_trial(trial, image_size=16, renderer="tiny") as world:
                poses[trial.task] = world.object_pose(task_objects(trial.task)[0])
    return poses


# -- a sweep -------------------------------------------------------------------------------

def _summary(records: List[dict], extras: List[dict]) -> dict:
    counted = [r for r, x in zip(records, extras) if not x["excluded"]]
    successes = sum(r["success"] for r in counted)
    failures = failure_breakdown(counted)
    per_task = {}
    for task in task_names():
        rows = [r for r in counted if r["task"] == task]
        if not rows:
            continue
        per_task[task] = {
            "success_rate": sum(r["success"] for r in rows) / len(rows),
            "translation_error_m": _mean([r["translation_error_m"] for r in rows]),
            "rotation_error_deg": _mean([r["rotation_error_deg"] for r in rows]),
            "rotation_error_sym_deg": _mean([r["rotation_error_sym_deg"] for r in rows]),
            "matches": _mean([r["matches"] for r in rows]),
            "trials": len(rows),
            "failures": failure_breakdown(rows),
        }
        staged = [r.get("stages") or [] for r in rows]
        if any(len(st) > 1 for st in staged):
            n = max(len(st) for st in staged)
            per_task[task]["stage_success_rate"] = [
                sum(bool(st[i].get("success")) for st in staged if len(st) > i) / len(rows)
                for i in range(n)]
            per_task[task]["stage_align_seconds_median"] = [
                _median([st[i].get("align_seconds") for st in staged if len(st) > i])
                for i in range(n)]
    align = [r["align_seconds"] for r in counted if _finite(r["align_seconds"])]
    return {
        "success_rate": successes / len(counted) if counted else float("nan"),
        "successes": successes,
        "trials": len(counted),
        "excluded": len(records) - len(counted),
        "crashed": sum(x["traceback"] is not None for x in extras),
        "unreachable": failures["unreachable"],
        "failures": failures,
        "per_task": per_task,
        "align_seconds_median": float(np.median(align)) if align else float("nan"),
        "align_seconds_mean": float(np.mean(align)) if align else float("nan"),
        "peak_rss_mib": max((x["peak_rss_mib"] for x in extras), default=float("nan")),
        "run_rss_increase_mib": max((x["rss_increase_mib"] for x in extras), default=float("nan")),
        "simulator_peak_rss_mib": _nanmax(x.get("simulator_peak_rss_mib") for x in extras),
    }


def _median(values) -> float:
    values = [v for v in values if v is not None and _finite(v)]
    return float(np.median(values)) if values else float("nan")


def _nanmax(values) -> float:
    values = [v for v in values if _finite(v)]
    return max(values) if values else float("nan")


def _finite(x) -> bool:
    return x is not None and math.isfinite(x)


def _mean(values) -> float:
    values = [v for v in values if _finite(v)]
    return float(np.mean(values)) if values else float("nan")


#: The reference speed, ms: :func:`speed_probe_ms`'s workload (cross-checked brute-force Hamming
#: matching of two sets of 4,800 descriptors) on the 2-core machine the speed targets of
#: ``benchmarks/`` are stated for. ``probe / REFERENCE_PROBE_MS`` is how much slower a machine runs.
REFERENCE_PROBE_MS = 114.0


def speed_probe_ms(repeats: int = 3) -> float:
    """Median time of a fixed workload on this machine, milliseconds: OpenCV's cross-checked
    brute-force Hamming matching of two fixed sets of 4,800 random 32-byte descriptors.

    A shared machine drifts in speed (a sweep's alignment median can vary by 1.7 times within
    an hour, and the probe with it). The workload is the one :data:`REFERENCE_PROBE_MS` was
    timed on (brute force costs the same on random as on ORB descriptors), so
    ``probe / REFERENCE_PROBE_MS`` says how much slower than the reference the machine runs now,
    and two runs' times compare only when their probes agree. Every sweep records it before and
    after its trials.

    Examples
    --------
    >>> slower = speed_probe_ms() / REFERENCE_PROBE_MS  # doctest: +SKIP
    """
    import cv2

    rng = np.random.default_rng(0)
    a, b = (rng.integers(0, 256, (4800, 32), dtype=np.uint8) for _ in range(2))
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        matcher.match(a, b)
        times.append(time.perf_counter() - t0)
    return float(1000 * np.median(times))


def machine_info(jobs: int, backend: str, simulator: str = "process",
                 probe_ms: Sequence[float] = ()) -> dict:
    """``results.json``'s ``machine``: platform, versions, how the sweep ran, and the
    :func:`speed_probe_ms` figures measured before and after its trials."""
    import joblib

    from .sim import api_version
    return {"platform": platform.platform(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
            "numpy": np.__version__, "joblib": joblib.__version__,
            "pybullet_api": api_version(),
            "jobs": jobs, "backend": backend, "simulator": simulator,
            "speed_probe_ms": [round(float(x), 2) for x in probe_ms]}


def _dask_client(scheduler: Optional[str]):
    try:
        import distributed  # noqa: F401  (registers joblib's "dask" backend)
    except ImportError:
        raise EvalError("--backend dask needs Dask's distributed scheduler, which is not installed: "
                        "pip install dask distributed") from None
    return distributed.Client(scheduler) if scheduler else distributed.Client()


def _parallel_context(backend: str, jobs: int, scheduler: Optional[str]):
    if backend not in BACKENDS:
        raise EvalError(f"unknown backend {backend!r}; choose one of {list(BACKENDS)}")
    if backend == "dask":
        client = _dask_client(scheduler)
        return client, parallel_config(backend="dask", n_jobs=jobs)
    return None, parallel_config(backend="loky", n_jobs=jobs)


def _sweep_header(suite: Suite, suite_path, runs, perturbation, limit, simulator="process",
                  table="wood") -> dict:
    return {"suite": suite.name, "suite_file": str(suite_path), "runs": [r.key for r in runs],
            "overrides": [to_jsonable(r.overrides) for r in runs], "perturbation": perturbation.to_json(),
            "trials": [t.id for t in suite.trials[:limit]], "simulator": simulator, "table": table}


def _prepare_out(out: Path, header: dict, resume: bool, force: bool) -> Dict[str, dict]:
    """Check the output folder; return the finished records to keep (``resume``)."""
    if resume and force:
        raise EvalError("choose --resume or --force, not both")
    partial, sweep = out / "partial.jsonl", out / "sweep.json"
    occupied = any((out / f).exists() for f in ("results.json", "partial.jsonl"))
    if occupied and not (resume or force):
        raise EvalError(f"{out} already holds results; pass --resume to complete that sweep or "
                        "--force to overwrite it")
    out.mkdir(parents=True, exist_ok=True)
    done: Dict[str, dict] = {}
    if force:
        for f in ("results.json", "partial.jsonl", "sweep.json", "table.md", "table.csv", "success.png"):
            (out / f).unlink(missing_ok=True)
    elif resume and partial.exists():
        old = json.loads(sweep.read_text()) if sweep.exists() else None
        if old is not None and old != header:
            raise EvalError(f"{out} holds another sweep ({old['suite']}, runs {old['runs']}); "
                            "--resume completes the same sweep only: use another --out or --force")
        for line in partial.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut short by the interruption
            done[f"{rec['run']}|{rec['trial']['id']}"] = rec
    sweep.write_text(json.dumps(header, indent=1))
    return done


@dataclass(frozen=True)
class SweepSettings:
    """Everything :func:`run_sweep` is told, in one object (its keywords build one).

    Parameters
    ----------
    suite_path : str or Path
        A suite file; a malformed trial raises :class:`~litebot.scenes.SceneError` naming it
        before anything runs.
    out : str or Path
        Output folder. One that holds results is refused unless ``resume`` or ``force``.
    presets : sequence of str
        Keys of ``litebot.bot.PRESETS``; several compare on the same trials.
    methods : sequence of str
        Keys of :data:`METHODS`, each applied on top of each preset; empty keeps the presets'.
    jobs : int
        Worker processes (joblib ``n_jobs``; -1 all cores).
    backend : {"loky", "dask"}
        joblib's backend; ``"dask"`` runs on a ``distributed.Client(scheduler)``.
    scheduler : str, optional
        The Dask scheduler's address; a local cluster when None.
    resume, force : bool
        Complete the sweep in ``out`` / overwrite it.
    demos : str or Path
        The demonstration corpus (``litebot.demo.load_corpus``); workers must see it at the same
        absolute path (a relative one is resolved here, against this process's folder).
    limit : int, optional
        Run only the first ``limit`` trials.
    perturbation : Perturbation
        Sim-to-real knobs (:mod:`litebot.sim.perturb`).
    overrides : dict, optional
        Config fields for every run (see :class:`RunSpec`), e.g. ``{"replay_steps": 50}``.
        ``image_size`` and ``renderer`` default to the corpus's: live images are taken with the
        camera the demonstrations were recorded with (the ``thesis`` preset's 1024 px
        TinyRenderer would otherwise refuse a 512 px EGL corpus).
    bot_factory : callable, optional
        ``bot_factory(corpus, config)`` returns an object with ``run(robot)``; defaults to
        ``litebot.bot.LiteBot``. It must be picklable for workers.
    demo_poses : dict of str -> ndarray of shape (4, 4), optional
        :func:`demo_object_poses`, when already computed.
    progress : bool
        Show a progress bar.
    simulator : {"process", "inline"}
        Each trial's world in a child process of the worker (LiteBot's peak RSS is then its
        own, the simulator's is reported apart as ``simulator_peak_rss_mib``), or in the worker
        itself (the thesis's setting: one figure for both).
    table : {"wood", "grey"}, optional
        The table's look in every trial; by default the corpus's (``meta.extra["table"]``, which
        ``data/record_demos.py --table`` writes; wood when absent).
    """

    suite_path: object
    out: object
    presets: Sequence[str] = ("default",)
    methods: Sequence[str] = ()
    jobs: int = 1
    backend: str = "loky"
    scheduler: Optional[str] = None
    resume: bool = False
    force: bool = False
    demos: object = "data/demos"
    limit: Optional[int] = None
    perturbation: Perturbation = Perturbation()
    overrides: Optional[dict] = None
    bot_factory: Optional[Callable] = None
    demo_poses: Optional[Dict[str, np.ndarray]] = None
    progress: bool = True
    simulator: str = "process"
    table: Optional[str] = None


def run_sweep(suite_path, out, presets: Sequence[str] = ("default",), methods: Sequence[str] = (),
              jobs: int = 1, backend: str = "loky", scheduler: Optional[str] = None,
              resume: bool = False, force: bool = False, demos="data/demos",
              limit: Optional[int] = None, perturbation: Perturbation = Perturbation(),
              overrides: Optional[dict] = None, bot_factory: Optional[Callable] = None,
              demo_poses: Optional[Dict[str, np.ndarray]] = None, progress: bool = True,
              simulator: str = "process", table: Optional[str] = None) -> dict:
    """Run a suite for each preset (times each method) and write the results to ``out``.

    The parameters are the fields of :class:`SweepSettings`, which this builds for
    :func:`sweep`.

    Returns
    -------
    dict
        What ``results.json`` holds.
    """
    return sweep(SweepSettings(suite_path, out, presets, methods, jobs, backend, scheduler, resume,
                               force, demos, limit, perturbation, overrides, bot_factory,
                               demo_poses, progress, simulator, table))


def _sweep_runs(settings: SweepSettings, first) -> List[RunSpec]:
    """The runs, each config checked, with the live camera the demonstrations were recorded
    with unless the overrides say otherwise."""
    overrides = dict(settings.overrides or {})
    overrides.setdefault("image_size", int(first.meta.image_size[0]))
    overrides.setdefault("renderer", first.meta.renderer)
    runs = [RunSpec(p, m, overrides) for p in settings.presets
            for m in (list(settings.methods) or [None])]
    check_runs(runs)
    _world_class(settings.simulator)  # an unknown placement fails here, before anything runs
    for run in runs:
        make_config(run)  # a bad override fails here, before anything runs
    return runs


def sweep(settings: SweepSettings) -> dict:
    """:func:`run_sweep` with its settings in one object.

    Returns
    -------
    dict
        What ``results.json`` holds.
    """
    s = settings
    suite = load_suite(s.suite_path)
    corpus = _load_corpus(str(s.demos))
    first = next(iter(corpus))
    table = s.table or first.meta.extra.get("table", "wood")
    if table not in ("wood", "grey"):
        raise EvalError(f"table must be 'wood' or 'grey', got {table!r}")
    runs = _sweep_runs(s, first)
    if s.limit is not None and s.limit < 1:
        raise EvalError(f"limit must be >= 1, got {s.limit}")
    trials = suite.trials[:s.limit]
    out = Path(s.out)
    header = _sweep_header(suite, s.suite_path, runs, s.perturbation, s.limit, s.simulator, table)
    done = _prepare_out(out, header, s.resume, s.force)
    client, context = _parallel_context(s.backend, s.jobs, s.scheduler)
    todo = [(run, t) for run in runs for t in trials if f"{run.key}|{t.id}" not in done]
    probe = [speed_probe_ms()]
    try:
        if todo:
            poses = (s.demo_poses if s.demo_poses is not None
                     else demo_object_poses(simulator=s.simulator))
            # workers may start elsewhere (a Dask cluster's, in their own folders): ship a path
            # that means the same there, not one relative to this process's working directory
            shared = TrialSettings(str(Path(s.demos).resolve()), poses, s.perturbation,
                                   s.bot_factory, s.simulator, table)
            _run_todo(todo, out / "partial.jsonl", done, shared, context, s.progress)
    finally:
        if client is not None:
            client.close()
    probe.append(speed_probe_ms())
    results = assemble(suite.name, runs, trials, done,
                       {**machine_info(s.jobs, s.backend, s.simulator, probe), "table": table},
                       s.perturbation)
    write_outputs(results, out)
    return results


def _run_todo(todo, partial: Path, done: dict, settings: TrialSettings, context,
              progress: bool) -> None:
    from tqdm.auto import tqdm
    with context, partial.open("a") as sink:
        parallel = Parallel(return_as="generator_unordered")
        tasks = (delayed(_run_keyed)(run, trial, settings) for run, trial in todo)
        bar = tqdm(total=len(todo), desc="litebot eval", unit="trial", disable=not progress)
        try:
            for rec in parallel(tasks):
                done[f"{rec['run']}|{rec['trial']['id']}"] = rec
                sink.write(json.dumps(rec) + "\n")
                sink.flush()  # an interruption keeps every finished trial
                bar.set_postfix_str(f"{rec['run']} {rec['trial']['id']}: "
                                    f"{'ok' if rec['trial']['success'] else 'failed'}")
                bar.update()
        finally:
            bar.close()


def _run_keyed(run, trial, settings: TrialSettings) -> dict:
    rec = trial_record(trial, run, settings)
    rec["run"] = run.key
    return rec


def assemble(suite_name: str, runs, trials, done: dict, machine: dict, perturbation) -> dict:
    """``results.json`` from the finished records, runs and trials in the suite's order."""
    out_runs = []
    for run in runs:
        recs = [done[f"{run.key}|{t.id}"] for t in trials if f"{run.key}|{t.id}" in done]
        config = make_config(run)
        # .get: a partial.jsonl written before a field existed still assembles
        records = [{k: r["trial"].get(k) for k in TRIAL_FIELDS} for r in recs]
        for rec in records:
            if rec["cause"] is None:
                rec["cause"] = failure_cause(rec)
        out_runs.append({"preset": run.preset, "method": run.method or method_name(config.estimate),
                         "config": config_json(config), "trials": records,
                         "summary": _summary(records, recs)})
    return {"suite": suite_name, "runs": out_runs, "machine": {**machine, "perturbation": perturbation.to_json()},
            "litebot_version": __version__}


# -- outputs ---------------------------------------------------------------------------------

def run_label(run: dict, runs: List[dict]) -> str:
    """A row's name: Table 4.2's method name, with the preset unless the rows are one preset's
    methods (a ``--methods`` sweep), so a lone ``default`` run is not mistaken for Table 4.2's
    plain ORB + GMS row."""
    label = METHOD_LABELS.get(run["method"], run["method"])
    presets = {r["preset"] for r in runs}
    methods = [r["method"] for r in runs]
    if len(runs) == 1 or len(presets) > 1 or len(set(methods)) < len(methods):
        label = f"{run['preset']}: {label}"
    return label


def format_value(x, spec: str, unit: str = "") -> str:
    """``x`` formatted with ``spec`` and ``unit`` appended, or ``"-"`` when it is None, NaN or
    infinite (a figure a run did not measure), for tables and captions."""
    return "-" if not _finite(x) else f"{x:{spec}}{unit}"


def cell(stats: Optional[dict]) -> str:
    """One Table 4.2 cell: ``d=0.0051m θ=25.8° n=95.4 s=80%``."""
    if not stats:
        return "-"
    return (f"d={format_value(stats['translation_error_m'], '.4f', 'm')} θ={format_value(stats['rotation_error_deg'], '.1f', '°')} "
            f"n={format_value(stats['matches'], '.1f')} s={format_value(100 * stats['success_rate'], '.0f', '%')}")


def caption(results: dict) -> str:
    """The table's caption: success, memory and time per run, against the thesis's 4.3."""
    parts = []
    for run in results["runs"]:
        s = run["summary"]
        sim = s.get("simulator_peak_rss_mib")
        memory = (f"peak RSS {format_value(s['peak_rss_mib'], '.0f')} MiB LiteBot's process"
                  + (f", simulator's process {format_value(sim, '.0f')} MiB" if _finite(sim)
                     else " with the simulator in it"))
        parts.append(f"{run_label(run, results['runs'])}: {s['successes']}/{s['trials']} "
                     f"({format_value(100 * s['success_rate'], '.1f', '%')}), {memory} "
                     f"(run's own +{format_value(s['run_rss_increase_mib'], '.0f')} MiB), live capture to aligned "
                     f"median {format_value(s['align_seconds_median'], '.2f')} s"
                     + (f", {s['unreachable']} unreachable (a keyframe out of the arm's reach)"
                        if s.get("unreachable") else "")
                     + (f", {s['excluded']} excluded (fell off the table)" if s["excluded"] else ""))
    return (f"Suite {results['suite']!r}, litebot {results['litebot_version']}. " + "; ".join(parts)
            + ". Thesis 4.3: peak 6.58 GiB with the ViT, 874 MiB without it; 6.11 s mean from live "
            "image to aligned.")


def table_rows(results: dict):
    tasks = [t for t in task_names() if any(t in r["summary"]["per_task"] for r in results["runs"])]
    return tasks, [(run_label(r, results["runs"]), [r["summary"]["per_task"].get(t) for t in tasks])
                   for r in results["runs"]]


def table_markdown(results: dict) -> str:
    """Table 4.2's layout: one row per run, one column per object, each cell d, θ, n, s."""
    tasks, rows = table_rows(results)
    lines = ["| | " + " | ".join(t.capitalize() for t in tasks) + " |",
             "|---|" + "---|" * len(tasks)]
    lines += ["| " + label + " | " + " | ".join(cell(c) for c in cells) + " |" for label, cells in rows]
    staged = stages_markdown(results)
    return ("\n".join(lines) + "\n\n" + caption(results) + "\n\n## Failures by cause\n\n"
            + failures_markdown(results) + (f"\n## Per stage\n\n{staged}" if staged else ""))


def stages_markdown(results: dict) -> str:
    """The tasks of several stages (thesis 5.1): each stage's success (its ground truth:
    :func:`stage_records`) beside the whole task's, and each stage's alignment median; "" when
    no task has more than one."""
    lines = []
    for run in results["runs"]:
        label = run_label(run, results["runs"])
        for task, t in run["summary"]["per_task"].items():
            rates = t.get("stage_success_rate")
            if not rates:
                continue
            cells = " | ".join(f"{100 * r:.0f} %" for r in rates)
            align = ", ".join("-" if not _finite(a) else f"{a:.2f} s"
                              for a in t.get("stage_align_seconds_median", []))
            lines.append(f"| {label} | {task} | {cells} | {100 * t['success_rate']:.0f} % "
                         f"({t['trials']} trials) | {align} |")
    if not lines:
        return ""
    n = max(len(t.get("stage_success_rate") or []) for run in results["runs"]
            for t in run["summary"]["per_task"].values())
    head = ("| run | task | " + " | ".join(f"stage {i + 1}" for i in range(n))
            + " | whole task | align median per stage |")
    return "\n".join([head, "|---|---|" + "---:|" * (n + 1) + "---|"] + lines) + "\n"


def failures_markdown(results: dict) -> str:
    """The failure breakdown by cause (:func:`failure_cause`): one row per run and task (and the
    run's total), one column per cause of :data:`CAUSES`, counts of failed trials."""
    tasks, _ = table_rows(results)
    lines = ["| run | task | " + " | ".join(c.replace("_", " ") for c in CAUSES) + " |",
             "|---|---|" + "---:|" * len(CAUSES)]
    for run in results["runs"]:
        s = run["summary"]
        label = run_label(run, results["runs"])
        rows = [(t, s["per_task"][t].get("failures")) for t in tasks if t in s["per_task"]]
        rows.append(("all", s.get("failures")))
        for task, counts in rows:
            counts = counts or {}
            lines.append(f"| {label} | {task} | " + " | ".join(str(counts.get(c, 0)) for c in CAUSES)
                         + " |")
    return "\n".join(lines) + "\n"


def table_csv(results: dict) -> str:
    tasks, rows = table_rows(results)
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["method", "object", "translation_error_m", "rotation_error_deg",
                     "rotation_error_sym_deg", "matches", "success_rate", "trials"])
    for label, cells in rows:
        for task, c in zip(tasks, cells):
            if c:
                writer.writerow([label, task, c["translation_error_m"], c["rotation_error_deg"],
                                 c["rotation_error_sym_deg"], c["matches"], c["success_rate"], c["trials"]])
    return buf.getvalue()


def write_outputs(results: dict, out) -> None:
    """Write results.json, table.md and table.csv into ``out`` (each atomically). Figure 4.6's
    ``success.png`` is the pictures' side: :func:`litebot.viz.evaluate.write_success_png`, which
    ``litebot eval`` calls."""
    out = Path(out)
    _atomic_write(out / "results.json", json.dumps(results, indent=1, allow_nan=True))
    _atomic_write(out / "table.md", table_markdown(results))
    _atomic_write(out / "table.csv", table_csv(results))


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def load_results(out) -> dict:
    """Read ``results.json`` from a folder (or the file itself)."""
    path = Path(out)
    return json.loads((path / "results.json" if path.is_dir() else path).read_text())


def comparable(results: dict) -> list:
    """The trials of every run without wall times: equal for two sweeps of the same suite."""
    return [[_untimed(t) for t in run["trials"]] for run in results["runs"]]


def _untimed(record: dict) -> dict:
    """A trial record without its wall times, its stages' included."""
    out = {k: v for k, v in record.items() if k not in TIMING_FIELDS}
    if out.get("stages"):
        out["stages"] = [{k: v for k, v in st.items() if k not in TIMING_FIELDS}
                         for st in out["stages"]]
    return out
