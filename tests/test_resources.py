"""litebot.resources: the resident-set figures, and their fallbacks where /proc cannot be read."""

import builtins

from litebot import resources


def test_current_and_peak_resident_set_and_the_fallback_without_proc(monkeypatch):
    now, peak = resources.rss_mib(), resources.peak_rss_mib()
    assert 10 < now <= peak + 1
    real_open = builtins.open

    def no_proc(path, *args, **kwargs):
        if str(path).startswith("/proc/"):
            raise OSError("no /proc here")
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", no_proc)
    # without /proc: the peak from getrusage, and the current figure falls back to it
    assert resources.rss_mib() == resources.peak_rss_mib() > 10


def test_the_sampler_sees_a_block_grow():
    import gc

    import numpy as np

    # Garbage an earlier test left (arrays in reference cycles) could otherwise be freed inside
    # the block, by a collection the allocation triggers, as the 64 MiB come: the likely cause
    # of one full run's failure, where the resident set stood level (873.68 MiB before and at
    # the peak). The test passed alone and after the tests before it.
    gc.collect()
    gc.disable()
    try:
        with resources.RssSampler(period_s=0.001) as rss:
            block = np.ones(64 << 20, np.uint8)  # 64 MiB, touched
            block.sum()
    finally:
        gc.enable()
    assert rss.peak - rss.baseline > 50
