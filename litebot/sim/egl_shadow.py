"""The EGL plugin's shadow pass, which ``getCameraImage(shadow=0)`` does not turn off.

PyBullet's EGL plugin (bullet3 at the commit of pybullet 3.2.7's build, 6c888f4, Jan 2025)
keeps the ``shadow`` argument (``EGLRendererVisualShapeConverter::setShadow`` stores it in
``m_hasShadow``) and never reads it: every frame goes through
``GLInstancingRenderer::renderScene``, which draws the whole scene a first time into a shadow
map from the light and then a second time with the shadow-map shader, as long as the renderer's
file-level global ``bool useShadowMap = true`` holds. Only the example browser's GUI ever sets
that global; ``configureDebugVisualizer(COV_ENABLE_SHADOWS, 0)`` does not reach it in a DIRECT
client (bullet3 issues #2410 and #4454 report the shadows EGL draws regardless).

The global is not exported, but the plugin's shared object keeps its symbol table, so its
address is the plugin's load address (``/proc/self/maps``) plus the symbol's value: this module
writes that one byte, after checking the symbol is a 1-byte object holding 0 or 1. Linux and
ELF only; :func:`set_shadow_pass` says whether it could.
"""

from __future__ import annotations

import ctypes
import functools
import os
import struct
from typing import Optional

SYMBOL = b"useShadowMap"


class ShadowPassError(RuntimeError):
    """The EGL plugin's shadow pass cannot be switched here (no symbol table, not Linux)."""


class ShadowPassWarning(UserWarning):
    """A world asked for the shadow pass off and got it on (:class:`ShadowPassError`'s reason)."""


@functools.lru_cache(maxsize=4)
def symbol_value(path: str, name: bytes = SYMBOL) -> Optional[tuple]:
    """``(st_value, st_size)`` of symbol ``name`` in the ELF64 little-endian file ``path``'s
    ``.symtab``, or None when the file has no such symbol (or is no such file).

    Parameters
    ----------
    path : str
        A shared object.
    name : bytes
        The symbol's name as the file spells it (unmangled for a C++ global ``bool``).
    """
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:  # ELF, 64-bit, little-endian
        return None
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
    for _name, kind, _flags, _addr, offset, size, link, _info, _align, entsize in sections:
        if kind != 2:  # SHT_SYMTAB
            continue
        strings = sections[link][4]
        for at in range(offset, offset + size, entsize or 24):
            st_name, _info, _other, _shndx, value, st_size = struct.unpack_from("<IBBHQQ", data, at)
            start = strings + st_name
            if data[start:data.index(b"\0", start)] == name:
                return value, st_size
    return None


def load_address(path: str, maps: str = "/proc/self/maps") -> Optional[int]:
    """Where this process mapped the start of ``path`` (the ELF's base), or None."""
    real = os.path.realpath(path)
    try:
        with open(maps) as f:
            for line in f:
                fields = line.split(maxsplit=5)
                if (len(fields) == 6 and int(fields[2], 16) == 0
                        and os.path.realpath(fields[5].strip()) == real):
                    return int(fields[0].split("-")[0], 16)
    except OSError:
        return None
    return None


def _flag(plugin_path: str) -> ctypes.c_bool:
    found = symbol_value(plugin_path)
    base = load_address(plugin_path)
    if found is None or found[1] != 1 or base is None:
        raise ShadowPassError(
            f"cannot find the EGL plugin's {SYMBOL.decode()} flag (symbol {found}, loaded at "
            f"{base}) in {plugin_path}: its shadow pass stays on. Keep shadow_pass=True, or use "
            "renderer='tiny' (TinyRenderer honours shadow=0).")
    flag = ctypes.c_uint8.from_address(base + found[0])
    if flag.value not in (0, 1):
        raise ShadowPassError(f"the byte at {SYMBOL.decode()} holds {flag.value}, not a bool: "
                              "this plugin build is not the one this module was written for")
    return flag


def set_shadow_pass(plugin_path: str, enabled: bool) -> bool:
    """Switch the loaded EGL plugin's shadow pass; returns what it was.

    The flag is the plugin's, so it holds for every EGL world of the process (there is one at a
    time, :mod:`litebot.sim.world`), until set again or the plugin is loaded afresh.

    Parameters
    ----------
    plugin_path : str
        The plugin's file, as given to ``p.loadPlugin`` (after loading it).
    enabled : bool
        Draw the shadow map (the plugin's default) or not.

    Raises
    ------
    ShadowPassError
        When the flag cannot be found safely.
    """
    flag = _flag(plugin_path)
    was = bool(flag.value)
    flag.value = int(bool(enabled))
    return was
