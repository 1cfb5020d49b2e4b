"""Settings against outcomes: run LiteBot on a few trials for each value of a threshold (notebook 09).

:func:`sweep_settings` takes a handful of trials (e.g. from ``data/suites/thesis.json`` through
:func:`litebot.scenes.load_suite`), a base :class:`~litebot.bot.Config` and, per setting, the
values to try, e.g. ``{"align.threshold_mm": [0.5, 2, 8, 30],
"estimate.gms.threshold_factor": [2, 6, 12]}``. Each run builds a fresh simulated world for the
trial, runs :class:`~litebot.bot.LiteBot` in it and asks the simulator's task check
(:func:`litebot.sim.tasks.check`, ground truth) whether the task succeeded; one
:class:`SweepRow` per (setting, value, trial) comes back, to be plotted
(:func:`litebot.viz.run.sweep_figure`) or tabulated. A value equal to the base config's own is
run once and its rows shared by every setting, so the base costs one run per trial.

This is the small, in-process version of a sweep, for a notebook: ``litebot eval`` (:mod:`litebot.
evaluate`) runs whole suites in parallel, with pose errors and memory, for the figures of the
README. The demonstration is named by the trial's task (``LiteBot.run(task=...)``: with one
demonstration per task no look capture is taken), so retrieval does not mix into what a threshold
changes.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Sequence

from .settings import setting_value, with_setting

__all__ = ["SweepRow", "with_setting", "setting_value", "sweep_settings"]


@dataclass(frozen=True)
class SweepRow:
    """One run of a sweep.

    Attributes
    ----------
    setting : str
        The dotted name of the setting varied, e.g. ``"align.threshold_mm"``.
    value : float
        Its value in this run.
    trial : str
        The trial's id.
    task : str
    success : bool
        The simulator's task check after the run.
    status : str
        :attr:`litebot.bot.RunResult.status` (``"executed"``, ``"align_failed"``, ...).
    converged : bool or None
        Whether the alignment reached its threshold (None when it raised).
    iterations : int
        Captures of the alignment loop (0 when it raised).
    matches : int
        Matches that survived every filter on the first live capture (Table 4.2's ``n``).
    align_seconds : float
        From the first live capture to aligned, seconds (``nan`` when it raised).
    run_seconds : float
        The whole ``LiteBot.run``, seconds (the world's build not counted).
    message : str
        The run's message (why it stopped).
    """

    setting: str
    value: float
    trial: str
    task: str
    success: bool
    status: str
    converged: Optional[bool]
    iterations: int
    matches: int
    align_seconds: float
    run_seconds: float
    message: str

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


def _default_world(trial, config):
    from .sim import World

    return World.from_trial(trial, image_size=config.image_size, renderer=config.renderer,
                            segmentation=config.needs_segmentation, arm_visuals=False,
                            camera_up_m=config.camera_up_m)


def _first_matches(align_result) -> int:
    if align_result is None or not align_result.iterations:
        return 0
    m = align_result.iterations[0].estimate.matches
    return 0 if m is None else len(m)


def _run_one(bot, trial, config, make_world) -> dict:
    world = make_world(trial, config)
    try:
        t0 = time.perf_counter()
        result = bot.run(world, task=trial.task)
        run_s = time.perf_counter() - t0
        outcome = world.check(trial.task)
    finally:
        world.close()
    a = result.align
    return dict(trial=trial.id, task=trial.task, success=bool(outcome), status=result.status,
                converged=None if a is None else bool(a.converged),
                iterations=0 if a is None else len(a.iterations),
                matches=_first_matches(a),
                align_seconds=float("nan") if a is None else float(a.align_seconds),
                run_seconds=run_s, message=result.message)


def sweep_settings(trials: Sequence, corpus, config, grid: Dict[str, Sequence[float]],
                   make_world: Optional[Callable] = None,
                   bot_factory: Optional[Callable] = None) -> List[SweepRow]:
    """Run LiteBot on every trial for each value of each setting in ``grid``.

    Parameters
    ----------
    trials : sequence of Trial
        The scenes (e.g. a few of ``load_suite(data_dir("suites", "thesis.json"))``).
    corpus : Corpus
        The demonstrations (``litebot.demo.load_corpus``).
    config : Config
        The base configuration; each run changes one setting of it (:func:`with_setting`).
    grid : dict of str -> sequence of float
        Dotted setting name -> the values to try.
    make_world : callable, optional
        ``make_world(trial, config)`` returns a fresh robot with ``check(task)`` and
        ``close()``: by default an in-process :class:`litebot.sim.World` built as the config
        says; :class:`litebot.sim.process.WorldProcess` fits too.
    bot_factory : callable, optional
        ``bot_factory(corpus, config)`` returns an object with ``run(robot, task=...)``;
        :class:`litebot.bot.LiteBot` by default.

    Returns
    -------
    list of SweepRow
        Ordered by setting, value, then trial. The base config's own value of a setting is run
        once for all settings.
    """
    if make_world is None:
        make_world = _default_world
    if bot_factory is None:
        from .bot import LiteBot as bot_factory
    for name in grid:
        setting_value(config, name)  # an unknown name fails before anything runs
    done: Dict[tuple, List[dict]] = {}
    rows = []
    for name, values in grid.items():
        for value in values:
            cfg = with_setting(config, name, value)
            # the base config, whichever setting names it, is one key
            key = ("base",) if cfg == config else (name, value)
            if key not in done:
                bot = bot_factory(corpus, cfg)
                done[key] = [_run_one(bot, trial, cfg, make_world) for trial in trials]
            rows += [SweepRow(setting=name, value=float(value), **r) for r in done[key]]
    return rows
