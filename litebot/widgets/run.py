"""A panel that re-runs LiteBot with the thresholds set by its controls (notebook 09).

The panel takes a plain callback ``run(config) -> RunResult`` (for example one that builds a
fresh simulated world, runs :class:`litebot.bot.LiteBot` and returns its result), so what it
shows can be computed without a browser: set the controls, call ``panel.rerun()``, read
``panel.state``. ipywidgets is imported inside :func:`run_panel`; nothing is displayed.
"""

from __future__ import annotations

from typing import Callable

from litebot.bot import Config

#: Dots per inch the panel's error curve is drawn at: one figure pixel per screen pixel.
FIGURE_DPI = 72


def _summary(result) -> str:
    a = result.align
    lines = [f"<b>{result.status}</b>: {result.message}"]
    if a is not None:
        errs = ", ".join(f"{e:.2f}" for e in a.errors_mm)
        lines.append(f"iterations: {len(a.iterations)}; errors (mm): {errs}; "
                     f"align {a.align_seconds:.2f} s")
    return "<br>".join(lines)


def run_panel(run: Callable[[Config], object], config: Config = Config()):
    """Controls for the alignment threshold, iteration cap, step clip, loop and transfer method,
    and a button that re-runs ``run(config)`` with them.

    The step limits (``max_step_m``, ``max_step_deg``) are disabled while the loop is
    ``"thesis"``, which moves by the whole keypoint solve and clips nothing.

    Returns
    -------
    ipywidgets.VBox
        With ``.controls`` (dict of widgets), ``.state`` (dict: ``config``, ``result``,
        ``figure_png``, ``figure_inches``: the error curve's size, width and height in inches)
        and ``.rerun()``. The error curve is :data:`litebot.viz.run.ERROR_CURVE_SIZE` inches at
        :data:`FIGURE_DPI`, and its image widget is fixed at that many pixels.
    """
    import ipywidgets as w

    from litebot.viz import figure_png
    from litebot.viz.run import ERROR_CURVE_SIZE, error_curve_figure

    a = config.align
    controls = {
        "threshold_mm": w.FloatLogSlider(value=a.threshold_mm, base=10, min=-1, max=2.5, step=0.1,
                                         description="threshold (mm)"),
        "max_iterations": w.IntSlider(value=a.max_iterations, min=1, max=12, description="max iterations"),
        "max_step_m": w.FloatSlider(value=a.max_step_m, min=0.02, max=0.4, step=0.01,
                                    description="max step (m)"),
        "max_step_deg": w.FloatSlider(value=a.max_step_deg, min=5, max=180, step=5,
                                      description="max step (deg)"),
        "loop": w.Dropdown(options=["closed", "thesis"], value=a.loop, description="loop"),
        "transfer": w.Dropdown(options=["rigid", "paper"], value=config.transfer, description="transfer"),
    }
    for c in controls.values():
        c.style.description_width = "initial"
        if hasattr(c, "continuous_update"):
            c.continuous_update = False
    button = w.Button(description="run again", button_style="primary")
    summary = w.HTML()
    # shown at the pixels it is drawn with (4 x 2.6 inches at 72 dpi), never stretched to the page
    width_px, height_px = (round(FIGURE_DPI * v) for v in ERROR_CURVE_SIZE)
    image = w.Image(format="png", layout=w.Layout(width=f"{width_px}px", height=f"{height_px}px"))
    state = {"config": config, "result": None, "figure_png": b"", "figure_inches": None}

    def current_config() -> Config:
        v = {k: c.value for k, c in controls.items()}
        align = config.align.__class__(**{**config.align.__dict__, "threshold_mm": v["threshold_mm"],
                                          "max_iterations": v["max_iterations"],
                                          "max_step_m": v["max_step_m"],
                                          "max_step_deg": v["max_step_deg"], "loop": v["loop"]})
        return config.replace(align=align, transfer=v["transfer"])

    def rerun(_=None):
        cfg = current_config()
        result = run(cfg)
        state.update(config=cfg, result=result)
        summary.value = _summary(result)
        if result.align is not None:
            fig = error_curve_figure(result.align, cfg.align.threshold_mm, ERROR_CURVE_SIZE)
            state["figure_inches"] = tuple(fig.get_size_inches())
            state["figure_png"] = image.value = figure_png(fig, dpi=FIGURE_DPI)
        return result

    pending = w.HTML()

    def changed(_=None):
        # say what the next run will use, so a moved slider is visibly taken into account
        ran = state["config"]
        diffs = [f"{name} {getattr(ran.align, name, getattr(ran, name, None))} &rarr; {c.value}"
                 for name, c in controls.items()
                 if c.value != getattr(ran.align, name, getattr(ran, name, None))]
        pending.value = ("<i>changed: " + "; ".join(diffs) + " &mdash; press <b>run again</b></i>"
                         if diffs else "")

    def rerun_and_clear(_=None):
        result = rerun()
        changed()
        return result

    def step_limits_live(_=None):
        # the thesis's loop moves by the solve's whole t and R: no step limit applies to it
        for name in ("max_step_m", "max_step_deg"):
            controls[name].disabled = controls["loop"].value == "thesis"

    step_limits_live()
    controls["loop"].observe(step_limits_live, names="value")
    for c in controls.values():
        c.observe(changed, names="value")
    button.on_click(rerun_and_clear)
    box = w.VBox([w.HBox(list(controls.values())[:3]), w.HBox(list(controls.values())[3:] + [button]),
                  pending, summary, image])
    box.controls, box.state, box.rerun = controls, state, rerun_and_clear
    return box
