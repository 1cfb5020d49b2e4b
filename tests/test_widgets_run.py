"""The run panel, driven headless: its controls feed the config of the next run."""

from types import SimpleNamespace

from litebot.bot import preset
from litebot.widgets import run_panel


def test_controls_feed_the_next_run_and_say_so():
    seen = []

    def run(config):
        seen.append(config)
        return SimpleNamespace(status="executed", message=f"threshold {config.align.threshold_mm}",
                               align=None)

    panel = run_panel(run, preset("default"))
    first = panel.rerun()
    assert seen[-1].align.threshold_mm == preset("default").align.threshold_mm
    assert "executed" in panel.children[3].value and first is panel.state["result"]
    panel.controls["threshold_mm"].value = 10.0
    panel.controls["transfer"].value = "paper"
    pending = panel.children[2].value
    assert "threshold_mm" in pending and "paper" in pending  # the change is shown before re-running
    panel.rerun()
    assert seen[-1].align.threshold_mm == 10.0 and seen[-1].transfer == "paper"
    assert panel.children[2].value == ""  # nothing pending once it ran with them


def test_error_curve_is_sized_to_the_panel():
    import io

    import numpy as np
    from PIL import Image

    from litebot.viz.run import ERROR_CURVE_SIZE
    from litebot.widgets.run import FIGURE_DPI

    align = SimpleNamespace(errors_mm=np.array([40.0, 6.0, 0.8]), loop="closed", converged=True,
                            iterations=[None] * 3, align_seconds=0.3)
    panel = run_panel(lambda config: SimpleNamespace(status="executed", message="", align=align),
                      preset("default"))
    panel.rerun()
    width_in, height_in = panel.state["figure_inches"]
    assert (width_in, height_in) == ERROR_CURVE_SIZE and width_in <= 5.0 and height_in <= 3.0
    png = Image.open(io.BytesIO(panel.state["figure_png"]))
    assert png.size == (round(width_in * FIGURE_DPI), round(height_in * FIGURE_DPI))  # 288 x 187 px
    image = panel.children[-1]
    assert image.layout.width == f"{png.size[0]}px" and image.layout.height == f"{png.size[1]}px"


def test_step_limits_are_disabled_for_the_thesis_loop():
    panel = run_panel(lambda config: SimpleNamespace(status="executed", message="", align=None),
                      preset("default"))
    limits = [panel.controls[k] for k in ("max_step_m", "max_step_deg")]
    assert not any(c.disabled for c in limits)
    panel.controls["loop"].value = "thesis"
    assert all(c.disabled for c in limits)
    panel.controls["loop"].value = "closed"
    assert not any(c.disabled for c in limits)
