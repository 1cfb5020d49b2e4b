"""The ``litebot`` command line.

``litebot demo`` builds the default scene, moves the arm to the demonstration start pose,
captures the wrist view and writes ``out/wrist_rgb.png`` and ``out/wrist_depth.png``.

``litebot run`` runs LiteBot on one trial in a fresh simulated world (the default trial unless
``--suite FILE --trial ID`` or ``--trial-json`` says otherwise), checks the task with the
simulator's ground truth, and writes ``out/<trial id>/``: ``report.json``, the match drawing of
every alignment iteration, the error curve and a GIF of the run seen over the shoulder.

``litebot suite`` draws a fresh suite around the demonstrations' scenes, deterministic per seed,
keeping only trials that pass the feasibility check (:func:`litebot.scenes.generate_suite`,
:mod:`litebot.sim.feasibility`; a two-object task's objects are each checked in view from their
own stage's context pose).

``litebot eval`` runs a whole suite for one or more presets and methods, in parallel, and writes
``results.json``, Table 4.2's ``table.md``/``table.csv`` and Figure 4.6's ``success.png``
(:mod:`litebot.evaluate`).

``--plugin FILE`` (run, suite, eval; repeatable) imports a Python file that registers your own
objects and tasks (:func:`litebot.sim.objects.register_object`,
:func:`litebot.sim.tasks.register_task`) before anything runs, and names it in
``LITEBOT_PLUGINS`` so that the processes the command starts import it too; see
``examples/your_own_task.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


class DemoViewError(RuntimeError):
    """``litebot demo``'s wrist view holds no depth to show (the camera sees past everything)."""


def _depth_png(depth: np.ndarray, far: float) -> np.ndarray:
    """Depth in metres as an 8-bit picture: near bright, far dark, background black."""
    from .camera import valid_depth
    valid = valid_depth(depth, far)
    out = np.zeros(depth.shape, dtype=np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        scaled = 1.0 - np.clip((depth - lo) / max(hi - lo, 1e-6), 0.0, 1.0)
        out[valid] = (40 + 215 * scaled[valid]).astype(np.uint8)
    return out


def cmd_demo(args) -> int:
    from PIL import Image

    from .scenes import DEFAULT_TRIAL, trial_from_json
    from .sim import World, start_pose

    trial = trial_from_json(args.trial_json) if args.trial_json else DEFAULT_TRIAL
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with World.from_trial(trial, renderer=args.renderer, image_size=args.size) as world:
        t_scene = time.perf_counter() - t0
        target = trial.target.position
        X_WE = start_pose(target[:2], height=args.height)
        world.move_to(X_WE)
        obs = world.capture()
        from .camera import valid_depth
        seen = obs.depth[valid_depth(obs.depth, obs.far)]
        if not seen.size:
            raise DemoViewError(f"the wrist camera at {np.round(obs.X_WC[:3, 3], 3).tolist()} m sees "
                                f"nothing nearer than its far plane ({obs.far} m): lower --height, "
                                "or give a trial whose object stands on the table")
        Image.fromarray(obs.rgb).save(out / "wrist_rgb.png")
        Image.fromarray(_depth_png(obs.depth, obs.far)).save(out / "wrist_depth.png")
        report = {
            "trial": trial.id,
            "renderer": obs.renderer,
            "image_size": list(obs.size),
            "scene_seconds": round(t_scene, 3),
            "render_seconds": round(obs.meta["render_seconds"], 3),
            "end_effector_position_m": np.round(world.ee_pose()[:3, 3], 4).tolist(),
            "camera_position_m": np.round(obs.X_WC[:3, 3], 4).tolist(),
            "depth_range_m": [round(float(seen.min()), 3), round(float(seen.max()), 3)],
            "settled": world.settle_report,
        }
    (out / "demo.json").write_text(json.dumps(report, indent=2))
    print(f"litebot demo: scene {trial.id!r} built in {report['scene_seconds']} s; "
          f"renderer {report['renderer']}, {obs.size[0]}x{obs.size[1]} px")
    print(f"  arm at the start pose, end effector at {report['end_effector_position_m']} m")
    print(f"  wrist view rendered in {report['render_seconds']} s; depth "
          f"{report['depth_range_m'][0]}-{report['depth_range_m'][1]} m")
    print(f"  wrote {out / 'wrist_rgb.png'}, {out / 'wrist_depth.png'}, {out / 'demo.json'}")
    return 0


def _trial(args):
    from .scenes import DEFAULT_TRIAL, load_suite, trial_from_json

    if args.trial_json:
        return trial_from_json(args.trial_json)
    if args.suite:
        if not args.trial:
            raise ValueError("--suite needs --trial ID")
        return load_suite(args.suite)[args.trial]
    if args.trial:
        raise ValueError("--trial needs --suite FILE (or give the trial with --trial-json)")
    return DEFAULT_TRIAL


def cmd_run(args) -> int:
    from .bot import LiteBot, dumps, preset
    from .demo import load_corpus
    from .sim import world_class
    from .resources import peak_rss_mib
    from .viz.run import (FrameRecorder, error_curve_figure, iteration_matches_figure,
                          save_figure, write_gif)

    trial = _trial(args)
    config = preset(args.preset)
    if args.size:
        config = config.replace(image_size=args.size)
    if args.renderer:
        config = config.replace(renderer=args.renderer)
    if config.retrieval == "fixed" and config.fixed_demo is None and not args.task:
        config = config.replace(fixed_demo=trial.task)  # the thesis's memory test (4.3)
    out = Path(args.out) / trial.id
    out.mkdir(parents=True, exist_ok=True)
    corpus = load_corpus(args.demos, segmentation=config.needs_segmentation)
    bot = LiteBot(corpus, config)
    if args.task:
        bot.demos_of(args.task)  # an unknown task fails here, before the world is built
    t0 = time.perf_counter()
    # the whole arm is drawn: the GIF's shoulder view shows it (the wrist view is the same
    # without it, only slower; litebot.sim.urdfs)
    world_kwargs = dict(renderer=config.renderer, image_size=config.image_size,
                        segmentation=config.needs_segmentation, arm_visuals=True)
    with world_class(args.simulator).from_trial(trial, **world_kwargs) as world:
        t_scene = time.perf_counter() - t0
        recorder = FrameRecorder(world, lambda: world.shoulder_view((240, 180)), pieces=args.gif_pieces)
        recorder.snap()
        result = bot.run(recorder, task=args.task)
        outcome = world.check(trial.task)
        recorder.snap()
    sim_peak = getattr(world, "simulator_peak_rss_mib", None)
    memory = {"peak_rss_mib": round(peak_rss_mib(), 1), "simulator": args.simulator,
              "simulator_peak_rss_mib": None if sim_peak is None else round(sim_peak, 1)}
    report = result.to_json()
    report.update(trial=trial.to_json(), scene_seconds=round(t_scene, 3),
                  task_check={"success": outcome.success, "message": outcome.message}, memory=memory)
    (out / "report.json").write_text(json.dumps(report, indent=1))
    written = [out / "report.json"]
    if result.align is not None:
        for it in result.align.iterations:
            written.append(save_figure(iteration_matches_figure(it, bot.demos[result.demo].context),
                                       out / f"matches_{it.index:02d}.png"))
        written.append(save_figure(error_curve_figure(result.align, config.align.threshold_mm),
                                   out / "error_curve.png"))
    written.append(write_gif(recorder.frames, out / "run.gif"))

    _print_run(trial, config, world.renderer, bot, result, outcome, memory)
    print(f"  total {result.timings.get('total', 0):.1f} s; wrote {len(written)} files to {out}/")
    return 0 if outcome.success else 1


def _print_run(trial, config, renderer: str, bot, result, outcome, memory: dict) -> None:
    """``litebot run``'s summary: the demonstration chosen, each iteration, the offset, the
    outcome and the memory."""
    from .transfer import motion_at

    print(f"litebot run: trial {trial.id!r} (task {trial.task}), preset {config.name!r}, "
          f"{config.image_size}px {renderer}")
    r = result.ranking
    print(f"  demonstration: {result.demo!r} ({r.method}, score {r.best_score:.2f})"
          + (f" - {r.message}" if r.message else ""))
    if result.align is not None:
        for it in result.align.iterations:
            print(f"  iteration {it.index}: error {it.error_mm:8.2f} mm, {it.counts.get('inliers', 0)} "
                  f"inliers, decided {it.decided or '-'}")
        a = result.align
        print(f"  {a.reason}; align {a.align_seconds:.2f} s")
        cloud = bot.features(result.demo).cloud
        if cloud is not None and len(cloud.p_W):
            moved, turned = motion_at(a.offset, cloud.p_W.mean(axis=0))
            print(f"  offset: the object moved {100 * moved:.1f} cm and turned {turned:+.1f} deg from "
                  "its demonstration (at the centre of the demonstration's object points; the "
                  "matrix is in report.json)")
        else:
            print(f"  offset: turned {motion_at(a.offset, np.zeros(3))[1]:+.1f} deg (the matrix is in report.json)")
    print(f"  outcome: {result.status} - {result.message}")
    print(f"  task check (simulator): {'SUCCESS' if outcome.success else 'FAILED'} - {outcome.message}")
    print(f"  memory: peak RSS {memory['peak_rss_mib']:.0f} MiB LiteBot's process"
          + (f", {memory['simulator_peak_rss_mib']:.0f} MiB the simulator's"
             if memory["simulator_peak_rss_mib"] is not None else " (the simulator in it)"))


def cmd_suite(args) -> int:
    from .demo import load_corpus
    from .scenes import generate_suite
    from .sim.feasibility import Checker, stage_poses

    corpus = load_corpus(args.demos)
    check = None if args.unchecked else Checker(stage_poses(corpus), renderer=args.renderer)
    t0 = time.perf_counter()
    suite = generate_suite(args.seed, args.trials, tasks=args.tasks or None,
                           distractors=args.distractors, clutter=args.clutter, check=check,
                           demo_scenes=args.demo_scenes, jobs=args.jobs, progress=True)
    path = suite.save(args.out)
    meta = suite.meta
    tasks = meta["generator"]["tasks"]
    print(f"litebot suite: {len(suite)} trials of {', '.join(tasks)} (seed {args.seed}) in "
          f"{time.perf_counter() - t0:.0f} s, {sum(meta['draws'])} draws"
          + (" (unchecked)" if args.unchecked else ", each passing the feasibility check"))
    if meta["rejected"]:
        print("  rejected: " + "; ".join(f"{n} {why}" for why, n in sorted(meta["rejected"].items())))
    print(f"  with distractors: {sum(bool(t.distractors) for t in suite)}, with clutter: "
          f"{sum(bool(t.clutter) for t in suite)}; wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="litebot", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="build the default scene and capture the wrist view")
    demo.add_argument("--out", default="out", help="output folder (default: out)")
    demo.add_argument("--renderer", default="auto", choices=["auto", "egl", "tiny"])
    demo.add_argument("--size", type=int, default=1024, help="wrist image size in pixels (default 1024)")
    demo.add_argument("--height", type=float, default=0.65, help="start pose height in metres")
    demo.add_argument("--trial-json", help="a trial as JSON instead of the default scene")
    demo.set_defaults(func=cmd_demo)
    run = sub.add_parser("run", help="run LiteBot on one trial and check the task")
    run.add_argument("--suite", help="suite JSON file holding the trial")
    run.add_argument("--trial", help="trial id in the suite")
    run.add_argument("--trial-json", help="a trial as JSON (default: the default trial, mug-1)")
    run.add_argument("--preset", default="default", help="configuration preset (default, thesis)")
    run.add_argument("--demos", default="data/demos", help="folder of demonstrations")
    run.add_argument("--task", help="choose only among the demonstrations of this task "
                                    "(one: taken without a look capture)")
    run.add_argument("--out", default="out", help="output folder (default: out)")
    run.add_argument("--size", type=int, help="override the preset's wrist image size")
    run.add_argument("--renderer", choices=["auto", "egl", "tiny"], help="override the renderer")
    run.add_argument("--gif-pieces", type=int, default=3, help="GIF frames per arm move")
    run.add_argument("--simulator", default="process", choices=["process", "inline"],
                     help="the simulated world in its own process (default) or in LiteBot's")
    _add_plugin_option(run)
    run.set_defaults(func=cmd_run)
    suite = sub.add_parser("suite", help="draw a fresh suite of feasible trials from a seed")
    suite.add_argument("--seed", type=int, required=True, help="the seed: the same seed, the same suite")
    suite.add_argument("--trials", type=int, required=True, help="how many trials, spread over the tasks")
    suite.add_argument("--tasks", nargs="+", help="tasks to draw (default: every single-object "
                       "task with a demonstration scene and a task check; name lego_tray, "
                       "ball_tray or lego_jenga to draw the two-object ones)")
    suite.add_argument("--distractors", type=float, default=1 / 3,
                       help="share of trials with one or two distractors (default 1/3)")
    suite.add_argument("--clutter", type=float, default=0.0,
                       help="share of trials with a clutter object no demonstration knows (default 0)")
    suite.add_argument("--demos", default="data/demos", help="folder of demonstrations (start poses)")
    suite.add_argument("--demo-scenes", help="suite of the demonstrations' scenes (default "
                       "data/suites/demos.json)")
    suite.add_argument("--renderer", default="auto", choices=["auto", "egl", "tiny"])
    suite.add_argument("--jobs", type=int, default=1, help="trials checked in parallel")
    suite.add_argument("--unchecked", action="store_true", help="skip the feasibility check")
    suite.add_argument("--out", required=True, help="suite JSON file to write")
    _add_plugin_option(suite)
    suite.set_defaults(func=cmd_suite)
    add_eval_parser(sub)
    return parser


def _add_plugin_option(parser) -> None:
    parser.add_argument("--plugin", action="append", default=[], metavar="FILE",
                        help="a Python file (or module) that registers your own objects and tasks "
                             "(litebot.sim.objects.register_object, litebot.sim.tasks.register_task); "
                             "repeatable")


# -- litebot eval ----------------------------------------------------------------------------

def _light(text: str):
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3:
        raise argparse.ArgumentTypeError(f"--light takes x,y,z (a direction to the light), got {text!r}")
    return values


def _jitter(text: str):
    try:
        mm, deg = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--mount-jitter takes MM,DEG (e.g. 3,0.3), got {text!r}") from None
    return mm, deg


def _override(text: str):
    from .settings import parse_setting

    try:
        return parse_setting(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--set takes FIELD=VALUE (e.g. image_size=256), got {text!r}") from None


def add_eval_parser(subparsers):
    """Add ``litebot eval`` to a ``litebot`` argparse subparsers object; returns its parser."""
    from .evaluate import BACKENDS, METHODS, SIMULATORS

    p = subparsers.add_parser("eval", help="run LiteBot over a suite of trials and write Table 4.2",
                              description="Run LiteBot over a suite of trials in parallel and write "
                                          "Table 4.2 and Figure 4.6 (litebot.evaluate).")
    p.add_argument("--suite", required=True, help="suite JSON file (e.g. data/suites/thesis.json)")
    p.add_argument("--preset", action="append", default=None,
                   help="a preset of litebot.bot (default: default); repeat to compare presets")
    p.add_argument("--methods", nargs="+", default=[], metavar="METHOD",
                   help=f"Table 4.2 rows on top of each preset: {', '.join(METHODS)}")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (default 1; -1: all cores)")
    p.add_argument("--backend", default="loky", choices=BACKENDS, help="joblib backend (default loky)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address for --backend dask")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--resume", action="store_true", help="complete the interrupted sweep in --out")
    group.add_argument("--force", action="store_true", help="overwrite the results in --out")
    p.add_argument("--demos", default="data/demos", help="demonstration corpus (default data/demos)")
    p.add_argument("--limit", type=int, default=None, help="run only the first N trials")
    p.add_argument("--rgb-noise", type=float, default=0.0, metavar="SIGMA", help="RGB noise, grey levels")
    p.add_argument("--depth-noise", type=float, default=0.0, metavar="SIGMA_M", help="depth noise, metres")
    p.add_argument("--light", type=_light, default=None, metavar="X,Y,Z", help="direction to the light")
    p.add_argument("--mount-jitter", type=_jitter, default=(0.0, 0.0), metavar="MM,DEG",
                   help="camera mounting error: millimetres, degrees")
    p.add_argument("--seed", type=int, default=0, help="seed of the noise and jitter (default 0)")
    p.add_argument("--simulator", default="process", choices=SIMULATORS,
                   help="run each trial's world in its own process (default; LiteBot's memory is "
                        "then measured apart from the simulator's) or inline in the worker")
    p.add_argument("--table", default=None, choices=("wood", "grey"),
                   help="the table's look in every trial (default: the corpus's, else wood)")
    p.add_argument("--set", type=_override, action="append", default=[], metavar="FIELD=VALUE",
                   help="override a Config setting for every run, dotted (image_size, align.threshold_mm, estimate.gms.threshold_factor)")
    p.add_argument("--out", required=True, help="output folder")
    _add_plugin_option(p)
    p.set_defaults(func=cmd_eval)
    return p


def cmd_eval(args) -> int:
    """Run ``litebot eval``; prints the table and where the files went."""
    from .evaluate import run_sweep, table_markdown
    from .sim.perturb import Perturbation
    from .viz.evaluate import write_success_png
    perturbation = Perturbation(rgb_noise=args.rgb_noise, depth_noise=args.depth_noise, light=args.light,
                                mount_mm=args.mount_jitter[0], mount_deg=args.mount_jitter[1], seed=args.seed)
    try:
        results = run_sweep(args.suite, args.out, presets=args.preset or ["default"], methods=args.methods,
                            jobs=args.jobs, backend=args.backend, scheduler=args.scheduler,
                            resume=args.resume, force=args.force, demos=args.demos, limit=args.limit,
                            perturbation=perturbation, overrides=dict(args.set),
                            simulator=args.simulator, table=args.table)
    except KeyboardInterrupt:
        partial = Path(args.out) / "partial.jsonl"
        n = len(partial.read_text().splitlines()) if partial.exists() else 0
        print(f"\nlitebot eval: interrupted; {n} finished trial(s) kept in {partial}; "
              "run the same command with --resume to complete the sweep", file=sys.stderr)
        return 130
    write_success_png(results, args.out)
    print(table_markdown(results))
    print(f"wrote {', '.join(str(Path(args.out) / f) for f in ('results.json', 'table.md', 'table.csv', 'success.png'))}")
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from .settings import SettingError

    try:
        from .scenes import use_plugin
        for plugin in getattr(args, "plugin", None) or []:
            use_plugin(plugin)
        return args.func(args)
    except (ValueError, RuntimeError, SettingError) as e:  # our named errors derive from these
        print(f"litebot: {type(e).__name__}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
