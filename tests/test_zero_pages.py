"""Zero pages handed back to the kernel: only new, all-zero, private memory; the bytes read back
the same; a world renders the same frames with and without it."""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from litebot.sim.zero_pages import new_ranges

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _python(code: str, **env) -> dict:
    """Run ``code`` in a fresh single-threaded interpreter; it prints one JSON line last."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, capture_output=True,
                         text=True, timeout=300, env={**os.environ, **env}, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_new_ranges_is_an_interval_difference():
    assert new_ranges([], [(0, 8)], min_bytes=1) == [(0, 8)]
    assert new_ranges([(0, 8)], [(0, 8)], min_bytes=1) == []
    # a new block merged onto an old one's end, another split around an old one
    assert new_ranges([(0, 10), (50, 60)], [(0, 30), (40, 70)], min_bytes=1) == [(10, 30), (40, 50), (60, 70)]
    assert new_ranges([(0, 10)], [(0, 12)], min_bytes=4) == []  # too short to look at


MEMORY = """
    import hashlib, json, numpy as np
    from litebot.sim.zero_pages import zero_pages_released, PAGE
    def rss():
        return int([l for l in open("/proc/self/status") if l.startswith("VmRSS")][0].split()[1]) / 1024
    old = np.ones(16 << 20, np.uint8); old[:] = 0           # zeros that were there before
    with zero_pages_released() as freed:
        new = np.empty(32 << 20, np.uint8)
        new[:] = 0
        new[:8 << 20] = np.random.default_rng(0).integers(0, 256, 8 << 20, dtype=np.uint8)
        new[20 << 20] = 7                                      # one lone byte in a zero page
        digest = hashlib.sha1(new.tobytes()).hexdigest()
        before = rss()
    after = rss()
    same = hashlib.sha1(new.tobytes()).hexdigest() == digest
    new[30 << 20] = 5                                          # a released page takes writes again
    print(json.dumps({"reason": freed.reason, "mib": freed.mib, "drop": before - after, "same": same,
                      "written": int(new[30 << 20]), "old_zero": int(old.max()), "lone": int(new[20 << 20])}))
"""


def test_only_new_all_zero_pages_go_and_the_bytes_read_back_the_same():
    r = _python(MEMORY)
    assert r["reason"] == ""
    assert 23.9 <= r["mib"] <= 24.01, r        # 32 MiB less the 8 MiB of noise and the lone byte's page
    assert r["drop"] > 20, r                   # and the process holds that much less
    assert r["same"] and r["written"] == 5 and r["lone"] == 7 and r["old_zero"] == 0


def test_turned_off_by_the_environment_and_by_threads():
    r = _python(MEMORY, LITEBOT_KEEP_ZERO_PAGES="1")
    assert r["reason"] == "LITEBOT_KEEP_ZERO_PAGES is set" and r["mib"] == 0 and r["drop"] < 2
    r = _python("import threading, json, time\n"
                "threading.Thread(target=time.sleep, args=(5,), daemon=True).start()\n"
                "from litebot.sim.zero_pages import zero_pages_released\n"
                "with zero_pages_released() as f: pass\n"
                "print(json.dumps({'reason': f.reason}))")
    assert r["reason"] == "2 Python threads"


WORLD = """
    import json, sys, numpy as np
    from litebot.scenes import DEFAULT_TRIAL
    from litebot.sim import World
    w = World.from_trial(DEFAULT_TRIAL, image_size=256)
    obs = w.capture()
    np.savez(sys.argv[1], rgb=obs.rgb, depth=obs.depth, segmentation=obs.segmentation)
    hwm = int([l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1]) / 1024
    print(json.dumps({"renderer": w.renderer, "released": w.memory_released_mib, "hwm": hwm}))
"""


def test_a_world_renders_the_same_with_its_zero_pages_released(tmp_path):
    frames, runs = {}, {}
    for name, env in (("kept", {"LITEBOT_KEEP_ZERO_PAGES": "1"}), ("released", {})):
        path = tmp_path / f"{name}.npz"
        out = subprocess.run([sys.executable, "-c", textwrap.dedent(WORLD), str(path)], cwd=ROOT, text=True,
                             capture_output=True, timeout=300, env={**os.environ, **env}, check=True)
        runs[name] = json.loads(out.stdout.strip().splitlines()[-1])
        frames[name] = np.load(path)
    if runs["released"]["renderer"] != "egl":
        pytest.skip("EGL did not load here; the zero-filled buffer is EGL's")
    assert runs["kept"]["released"] == 0
    assert runs["released"]["released"] > 100          # the plugin's vertex buffer and the clients'
    assert runs["released"]["hwm"] < runs["kept"]["hwm"] - 100
    for key in ("rgb", "depth", "segmentation"):
        np.testing.assert_array_equal(frames["released"][key], frames["kept"][key])
