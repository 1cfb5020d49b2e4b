"""Handing back to the kernel the zero-filled memory that PyBullet's clients and EGL plugin
reserve and never use.

Measured in the simulator's process (pybullet 3.2.7, Debian's Mesa llvmpipe, 512 px frames):

* ``p.connect(p.DIRECT)`` adds ~30 MiB, 19 MiB of it zeros in one new 26 MiB block. A
  :class:`~litebot.sim.world.World` connects twice (its own client and the arm's kinematic twin).
* Loading the EGL plugin adds ~244 MiB. 136 MiB of it is one block holding only zeros: the
  plugin's ``GLInstancingRenderer`` asks OpenGL for a vertex buffer of 128 MiB of shapes plus
  8 MiB of instance data (its ``maxShapeCapacityInBytes`` and ``maxNumObjectCapacity`` of 128k,
  fixed in the plugin), and llvmpipe, which keeps buffers in the process's memory, zero-fills a
  buffer when it makes it, so every page is resident. The scene then fills ~4 MiB of it.

A page of a private anonymous mapping that holds only zeros can be returned with
``madvise(MADV_DONTNEED)``: the next access to it gets a fresh zero-filled page (madvise(2)), so
the program reads the same bytes as before, and a write simply takes a page again. So
:func:`zero_pages_released` notes the process's mappings before a call, and afterwards returns
the all-zero pages of the mappings the call made. Nothing else is touched: memory that held
anything but zeros, shared mappings, files, and memory that was there before.

The one hazard is another thread writing to one of those new pages between the check and the
``madvise``; so it runs only where this process has a single Python thread (the simulator's own
process; a script; not a Jupyter kernel, whose extra threads turn it off), and on Linux.
Setting the environment variable ``LITEBOT_KEEP_ZERO_PAGES`` (to anything) turns it off.
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading
from contextlib import contextmanager
from dataclasses import dataclass
from typing import List, Tuple

import numpy as np

PAGE = 4096
MADV_DONTNEED = 4

#: New blocks smaller than this are not looked at (1 MiB).
MIN_BYTES = 1 << 20


@dataclass
class Released:
    """What :func:`zero_pages_released` returned: ``bytes`` handed back, over ``scanned`` bytes of
    new mappings looked at (both 0 where it did not run, with ``reason`` saying why)."""

    bytes: int = 0
    scanned: int = 0
    reason: str = ""

    @property
    def mib(self) -> float:
        return self.bytes / 2 ** 20


def private_anonymous_ranges() -> List[Tuple[int, int]]:
    """``[(start, end), ...]`` byte addresses of this process's private, writable, anonymous
    mappings (``/proc/self/maps``; the ``[heap]`` and stacks are left out)."""
    ranges = []
    with open("/proc/self/maps") as f:
        for line in f:
            fields = line.split()
            if fields[1] != "rw-p" or len(fields) > 5:  # a sixth field names a file or [heap]
                continue
            start, end = (int(x, 16) for x in fields[0].split("-"))
            ranges.append((start, end))
    return ranges


def new_ranges(before, after, min_bytes: int = MIN_BYTES) -> List[Tuple[int, int]]:
    """The parts of ``after``'s ranges that no range of ``before`` covers, ``min_bytes`` or longer.

    A new block can be merged into a neighbour that was there before, so this is an interval
    difference rather than a comparison of whole ranges.

    Examples
    --------
    >>> new_ranges([(0, 10)], [(0, 30), (40, 45)], min_bytes=5)
    [(10, 30), (40, 45)]
    """
    out = []
    old = sorted(before)
    for start, end in sorted(after):
        pieces = [(start, end)]
        for a, b in old:
            if b <= start or a >= end:
                continue
            pieces = [piece for s, e in pieces for piece in ((s, min(e, a)), (max(s, b), e)) if piece[0] < piece[1]]
        out += [(s, e) for s, e in pieces if e - s >= min_bytes]
    return out


def release_zero_pages(ranges) -> Released:
    """``madvise(MADV_DONTNEED)`` each run of all-zero pages inside ``ranges`` (page-aligned).

    Only for memory no other thread is writing to (see the module's docstring).
    """
    libc = ctypes.CDLL(None, use_errno=True)
    libc.madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    released = Released()
    for start, end in ranges:
        pages = np.frombuffer((ctypes.c_uint8 * (end - start)).from_address(start), dtype=np.uint64)
        zero = ~pages.reshape(-1, PAGE // 8).any(axis=1)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], zero.astype(np.int8), [0]])))
        for first, stop in zip(edges[::2], edges[1::2]):
            length = int(stop - first) * PAGE
            if libc.madvise(start + int(first) * PAGE, length, MADV_DONTNEED) == 0:
                released.bytes += length
        released.scanned += end - start
    return released


def can_release() -> str:
    """Why zero pages cannot be released here ("" when they can)."""
    if os.environ.get("LITEBOT_KEEP_ZERO_PAGES"):
        return "LITEBOT_KEEP_ZERO_PAGES is set"
    if not sys.platform.startswith("linux"):
        return "not Linux"
    if threading.active_count() > 1:
        return f"{threading.active_count()} Python threads"
    return ""


@contextmanager
def zero_pages_released(enabled: bool = True):
    """Around a call that reserves memory (``p.connect``, loading the EGL plugin): afterwards,
    return the all-zero pages of the private anonymous mappings it made.

    Yields a :class:`Released`, filled in when the block ends.
    """
    released = Released(reason="" if enabled else "turned off")
    released.reason = released.reason or can_release()
    before = private_anonymous_ranges() if not released.reason else None
    yield released
    if before is not None:
        done = release_zero_pages(new_ranges(before, private_anonymous_ranges()))
        released.bytes, released.scanned = done.bytes, done.scanned
