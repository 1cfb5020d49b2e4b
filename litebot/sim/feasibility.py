"""Is a trial fit to evaluate on? On the table, in view, and solvable from ground truth.

A suite's trial is fair only if the task can be done there at all: every object settled on the
table, the task object is in the wrist camera's view from its demonstration's start pose (the
context pose ``X_WE``, where LiteBot takes its live capture), and the scripted ground-truth
solution (:func:`litebot.sim.tasks.scripted_solution`) succeeds, which proves the grasp or push
is within the arm's reach. :func:`check_trial` checks one trial; the scene generator
(:func:`litebot.scenes.generate_suite`) rejects every drawn trial it fails, and
``benchmarks/check_suite.py`` runs it over a written suite.

It reads ground truth, so it lives on the simulator's side.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, Mapping

import numpy as np

from ..scenes import Trial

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
        Each distractor's distance from the task object, metres (centre to centre, on the table).
    scripted : bool or None
        The scripted ground-truth solution succeeded (None: not tried).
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

    @property
    def ok(self) -> bool:
        return not self.reasons

    def __bool__(self) -> bool:
        return self.ok

    @property
    def message(self) -> str:
        return "; ".join(self.reasons) if self.reasons else "fit to evaluate on"


def _start_pose(start_poses: Mapping[str, np.ndarray], task: str) -> np.ndarray:
    if task not in start_poses:
        raise KeyError(f"no start pose for task {task!r}; known tasks are {sorted(start_poses)}: "
                       "pass the start pose of its demonstration (Demonstration.context.X_WE)")
    return np.asarray(start_poses[task], dtype=float)


def check_trial(trial: Trial, start_poses: Mapping[str, np.ndarray], image_size: int = 512,
                renderer: str = "auto", scripted: bool = True) -> Feasibility:
    """Build ``trial``'s scene and check that it is fit to evaluate on (module docstring).

    Parameters
    ----------
    trial : Trial
    start_poses : mapping of str to ndarray of shape (4, 4)
        Each task's demonstration start pose X_WE (its context's), metres.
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

    X_WE = _start_pose(start_poses, trial.task)
    reasons = []
    with World.from_trial(trial, image_size=image_size, renderer=renderer,
                          segmentation=True) as world:
        fell = [name for name, r in world.settle_report.items() if not r["on_table"]]
        if fell:
            reasons.append(f"fell off: {', '.join(fell)}")
        world.move_to(X_WE)
        obs = world.capture()
        visible = np.isin(obs.segmentation, world.objects[trial.task].bodies)
        pixels = int(visible.sum())
        if pixels < MIN_PIXELS * (image_size / 512) ** 2:
            reasons.append(f"out of view: the {trial.task} shows {pixels} px from its start pose "
                           f"(fewer than {MIN_PIXELS} at 512 px)")
        border = np.zeros_like(visible)
        border[:2, :] = border[-2:, :] = border[:, :2] = border[:, -2:] = True
        target = np.asarray(trial.target.position[:2])
        gaps = tuple(round(float(np.hypot(*(np.asarray(d.position[:2]) - target))), 3)
                     for d in trial.distractors + trial.clutter)
        if any(g < MIN_DISTRACTOR_M for g in gaps):
            reasons.append(f"crowded: a distractor stands {min(gaps):.3f} m from the {trial.task} "
                           f"(at least {MIN_DISTRACTOR_M} m)")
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
    return Feasibility(trial.id, not fell, pixels, bool((visible & border).any()), gaps, solved,
                       tuple(reasons))


def start_poses(corpus) -> Dict[str, np.ndarray]:
    """Each task's start pose X_WE from a corpus (the first demonstration of each task)."""
    poses: Dict[str, np.ndarray] = {}
    for demo in corpus:
        poses.setdefault(demo.task, np.asarray(demo.context.X_WE, dtype=float))
    return poses


class Checker:
    """A picklable feasibility check for :func:`litebot.scenes.generate_suite` (its ``check``):
    ``Checker(start_poses)(trial) -> Feasibility``."""

    def __init__(self, start_poses: Mapping[str, np.ndarray], image_size: int = 512,
                 renderer: str = "auto", scripted: bool = True):
        self.start_poses = {k: np.asarray(v, dtype=float) for k, v in start_poses.items()}
        self.image_size, self.renderer, self.scripted = image_size, renderer, scripted

    def __call__(self, trial: Trial) -> Feasibility:
        return check_trial(trial, self.start_poses, self.image_size, self.renderer, self.scripted)
