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
    import mmap

    import numpy as np

    # The 64 MiB come straight from the kernel, as a fresh anonymous mapping whose pages become
    # resident as they are written. Not np.ones: once glibc has raised its mmap threshold (to the
    # size of a freed mapped block, up to 32 MiB), arrays of that size live in its heap, and
    # neighbours freed together leave a hole whose pages stay resident; malloc serves 64 MiB from
    # such a hole and the resident set stays level. Seen twice in full runs (873.68 and 919.89 MiB
    # before and at the peak), never alone; reproduced with three freed 30 MiB arrays (+0.3 MiB).
    size = 64 << 20
    region = mmap.mmap(-1, size)
    try:
        with resources.RssSampler(period_s=0.001) as rss:
            np.frombuffer(region, np.uint8)[:] = 1  # every page touched
    finally:
        region.close()
    assert rss.peak - rss.baseline > 50
