"""Is a trial fit to evaluate on? On the table, in view, and solvable from ground truth.

A suite's trial is fair only if the task can be done there at all: every object settled on the
table, the task object is in the wrist camera's view from its demonstration's start pose (the
context pose ``X_WE``, where LiteBot takes its live capture), and the scripted ground-truth
solution (:func:`litebot.sim.tasks.scripted_solution`) succeeds, which proves the grasp or push
is within the arm's reach. :func:`check_trial` checks one trial; the scene generator
(:func:`litebot.scenes.generate_suite`) rejects every drawn trial it fails, and
``benchmarks/check_suite.py`` runs it over a written suite.

A two-object task (thesis 5.1, ``litebot.scenes.MULTISTAGE_TASKS``) is fair when each of its
objects is in view from its own stage's context pose (:func:`stage_poses`: the first object
from the first stage's, the object it is put into or onto from the second's, both taken in the
scene as built, before anything is held; the held object later covers the image's bottom edge,
2.5 % of a 512 px frame for the lego and 7 % for the ball) and the scripted solution, pick and
place, succeeds.

It reads ground truth, so it lives on the simulator's side.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Mapping

import numpy as np

from ..scenes import HALF_SIZE_M, Trial, task_objects

MIN_PIXELS = 500  # at 512 px: below this the object is a sliver at the image's edge
MIN_DISTRACTOR_M = 0.08  # centre to centre, on the table


@dataclass(frozen=True)
class Feasibility:
    """What :func:`check_trial` found; truthy when the trial is fit to evaluate on.

    Attributes
    ----------
    id : str
    on_table : bool
        Every object, distractor and clutter piece settled on the table.
    pixels : int
        The task object's pixels in the wrist view from its demonstration's start pose.
    cut_off : bool
        The object touches the image border (allowed: the thesis's suite had such trials).
    distractor_m : tuple of float
        Each distractor's distance from the task object, metres (centre to centre, on the table);
        for a two-object task from the nearer of the two, less the second's half size
        (``litebot.scenes.HALF_SIZE_M``: the tray's rim, the block's end).
    scripted : bool or None
        The scripted ground-truth solution succeeded (None: not tried).
    stage_pixels : tuple of int
        Each stage's object's pixels from that stage's context pose (``pixels`` first), for the
        stages whose poses were given.
    reasons : tuple of str
        Why the trial is unfit, each ``"<kind>: <detail>"`` with kind one of "fell off", "out of
        view", "crowded", "scripted solution failed", "out of reach"; empty when it is fit.
    """

    id: str
    on_table: bool
    pixels: int
    cut_off: bool
    distractor_m: tuple = ()
    scripted: object = None
    reasons: tuple = field(default_factory=tuple)
    stage_pixels: tuple = ()

    @property
    def ok(self) -> bool:
        return not self.reasons

    def __bool__(self) -> bool:
        return self.ok

    @property
    def message(self) -> str:
        return "; ".join(self.reasons) if self.reasons else "fit to evaluate on"


def _stage_poses(start_poses: Mapping[str, np.ndarray], task: str) -> np.ndarray:
    """The task's context poses as an array of shape (S, 4, 4): one pose, or one per stage."""
    if task not in start_poses:
        raise KeyError(f"no start pose for task {task!r}; known tasks are {sorted(start_poses)}: "
                       "pass the start pose of its demonstration (Demonstration.context.X_WE), or "
                       "each stage's (stage_poses)")
    return np.asarray(start_poses[task], dtype=float).reshape(-1, 4, 4)


def _gaps(trial: Trial) -> tuple:
    """Each distractor's and clutter piece's distance on the table from the nearest task object,
    less that object's half size when it is not the first (:data:`Feasibility.distractor_m`)."""
    first, *others = trial.targets
    out = []
    for d in trial.distractors + trial.clutter:
        gaps = [np.hypot(*np.subtract(d.position[:2], first.position[:2]))]
        gaps += [np.hypot(*np.subtract(d.position[:2], o.position[:2]))
                 - HALF_SIZE_M.get(o.name, 0.0) for o in others]
        out.append(round(float(min(gaps)), 3))
    return tuple(out)


def _in_view(world, name: str, X_WE: np.ndarray) -> tuple:
    """The object's pixels in the wrist view from ``X_WE``, and whether it touches the border."""
    world.move_to(X_WE)
    visible = np.isin(world.capture().segmentation, world.objects[name].bodies)
    border = np.zeros_like(visible)
    border[:2, :] = border[-2:, :] = border[:, :2] = border[:, -2:] = True
    return int(visible.sum()), bool((visible & border).any())


def check_trial(trial: Trial, start_poses: Mapping[str, np.ndarray], image_size: int = 512,
                renderer: str = "auto", scripted: bool = True) -> Feasibility:
    """Build ``trial``'s scene and check that it is fit to evaluate on (module docstring).

    Parameters
    ----------
    trial : Trial
    start_poses : mapping of str to ndarray of shape (4, 4) or (S, 4, 4)
        Each task's demonstration start pose X_WE (its context's), metres; or one per stage
        (:func:`stage_poses`), so that each stage's object is checked in view from its own
        stage's context pose (one pose checks the first object only).
    image_size : int
        Wrist image size in pixels (the demonstrations' is 512; ``MIN_PIXELS`` is for 512).
    renderer : {"auto", "egl", "tiny"}
    scripted : bool
        Also solve the task from ground truth (the slow part: a few seconds of physics).

    Returns
    -------
    Feasibility
        Falsy, with its ``reasons``, when the trial is unfit.
    """
    from .panda import UnreachableError
    from .tasks import check, scripted_solution
    from .world import World

    poses = _stage_poses(start_poses, trial.task)
    names = task_objects(trial.task)
    reasons = []
    with World.from_trial(trial, image_size=image_size, renderer=renderer,
                          segmentation=True) as world:
        fell = [name for name, r in world.settle_report.items() if not r["on_table"]]
        if fell:
            reasons.append(f"fell off: {', '.join(fell)}")
        views = [_in_view(world, name, X_WE) for name, X_WE in zip(names, poses)]
        for stage, (name, (pixels, _)) in enumerate(zip(names, views)):
            if pixels < MIN_PIXELS * (image_size / 512) ** 2:
                where = "its start pose" if stage == 0 else f"stage {stage}'s context pose"
                reasons.append(f"out of view: the {name} shows {pixels} px from {where} "
                               f"(fewer than {MIN_PIXELS} at 512 px)")
        gaps = _gaps(trial)
        if any(g < MIN_DISTRACTOR_M for g in gaps):
            reasons.append(f"crowded: a distractor stands {min(gaps):.3f} m from the {names[0]}"
                           + (f" or the {names[1]}" if len(names) > 1 else "")
                           + f" (at least {MIN_DISTRACTOR_M} m)")
        solved = None
        if scripted and not fell:
            try:
                scripted_solution(world, trial.task)
                outcome = check(world, trial.task)
                solved = bool(outcome)
                if not solved:
                    reasons.append(f"scripted solution failed: {outcome.message}")
            except UnreachableError as e:
                solved = False
                reasons.append(f"out of reach: the scripted solution: {e}")
    return Feasibility(trial.id, not fell, views[0][0], views[0][1], gaps, solved,
                       tuple(reasons), tuple(pixels for pixels, _ in views))


def start_poses(corpus) -> Dict[str, np.ndarray]:
    """Each task's start pose X_WE from a corpus (the first demonstration of each task)."""
    return {task: poses[0] for task, poses in stage_poses(corpus).items()}


def stage_poses(corpus) -> Dict[str, np.ndarray]:
    """Each task's context poses, one per stage, from a corpus (the first demonstration of each
    task): ndarray of shape (S, 4, 4), X_WE in metres (S = 1 for a single-stage task)."""
    poses: Dict[str, np.ndarray] = {}
    for demo in corpus:
        poses.setdefault(demo.task, np.stack([np.asarray(s.context.X_WE, dtype=float)
                                              for s in demo.stages]))
    return poses


class Checker:
    """A picklable feasibility check for :func:`litebot.scenes.generate_suite` (its ``check``):
    ``Checker(start_poses)(trial) -> Feasibility``; ``start_poses`` as :func:`check_trial` takes
    them (``stage_poses(corpus)`` checks every stage's object in view)."""

    def __init__(self, start_poses: Mapping[str, np.ndarray], image_size: int = 512,
                 renderer: str = "auto", scripted: bool = True):
        self.start_poses = {k: np.asarray(v, dtype=float) for k, v in start_poses.items()}
        self.image_size, self.renderer, self.scripted = image_size, renderer, scripted

    def __call__(self, trial: Trial) -> Feasibility:
        return check_trial(trial, self.start_poses, self.image_size, self.renderer, self.scripted)
