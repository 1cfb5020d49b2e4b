"""The package itself: a cheap import, lazy top-level names."""

import subprocess
import sys


def test_import_litebot_loads_no_heavy_module():
    code = ("import sys, litebot; heavy = [m for m in ('pybullet', 'torch', 'ipywidgets', 'cv2') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_lazy_names_resolve():
    import litebot
    from litebot.bot import LiteBot
    from litebot.demo import load

    assert litebot.LiteBot is LiteBot
    assert litebot.load_demo is load
    assert set(litebot.__all__) >= {"LiteBot", "load_corpus", "preset", "retrieve"}


def test_the_pipeline_runs_without_scipy_or_the_simulator():
    """LiteBot's own process holds the pipeline only: scipy costs ~40 MiB resident (issue 13),
    pybullet belongs to the simulator's process, matplotlib and ipywidgets to the faces."""
    code = ("import sys; from litebot import LiteBot, load_corpus; import litebot.align, "
            "litebot.estimate, litebot.retrieval, litebot.stages; heavy = [m for m in ('scipy', "
            "'pybullet', 'matplotlib', 'torch', 'ipywidgets') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
