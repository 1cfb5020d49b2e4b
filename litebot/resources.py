"""How much memory this process holds: its peak and current resident set, and a sampler.

Neutral ground for the simulator's process (:mod:`litebot.sim.process`), the evaluation's
workers (:mod:`litebot.evaluate`) and the command line, which all report the same figures.
"""

from __future__ import annotations

import os
import resource
import sys
import threading


def peak_rss_mib() -> float:
    """This process's peak resident set so far, MiB.

    Linux: ``VmHWM`` of /proc/self/status, the high-water mark of the current program image.
    Not ``getrusage``'s ``ru_maxrss``: Linux carries that across fork and exec, so a freshly
    started simulator (or joblib worker) would report its parent's size at the fork as its own
    (seen: a 60 MiB simulator reporting the 480 MiB of the process that started it). Elsewhere
    ``ru_maxrss``.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024  # kB
    except OSError:
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2 ** 20 if sys.platform == "darwin" else peak / 1024  # bytes on macOS, KiB on Linux


def reset_peak_rss() -> bool:
    """Start this process's peak resident set afresh from what it holds now (Linux: writing 5 to
    /proc/self/clear_refs resets ``VmHWM``), so a later :func:`peak_rss_mib` is the peak of what
    ran since. Returns False where that cannot be done (the peak then spans the process's life).
    """
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def rss_mib() -> float:
    """The process's resident set now, MiB (Linux /proc; falls back to the peak elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20
    except OSError:
        return peak_rss_mib()


class RssSampler:
    """Peak resident set of the process while a block runs, sampled every few milliseconds."""

    def __init__(self, period_s: float = 0.005):
        self.period_s, self.peak = period_s, 0.0
        self._stop = threading.Event()

    def _loop(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, rss_mib())
            self._stop.wait(self.period_s)

    def __enter__(self):
        self.baseline = self.peak = rss_mib()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, rss_mib())
