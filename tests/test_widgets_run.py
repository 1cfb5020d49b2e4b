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
