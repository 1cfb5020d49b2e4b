"""What the tutorial notebooks share: the fast flag, the reference list and the exercises' solutions.

Every notebook reads :func:`fast` once (``LITEBOT_FAST=1`` under ``make test`` and ``make book``'s
short mode) and ends with :func:`references` for the works it builds on. An exercise's solution
sits in a markdown cell inside ``<details>``, as a fenced ``python`` block that checks itself with
an ``assert``; :func:`solutions` finds those blocks, so the tests can run each one where it stands.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Dict, List, Tuple

FAST_ENV = "LITEBOT_FAST"
_OFF = {"", "0", "false", "no", "off"}

#: key -> (citation, link). Papers by their DOI or arXiv page; the thesis has no public link, so
#: notebooks cite it by section in their text.
REFERENCES: Dict[str, Tuple[str, str]] = {
    "kabsch1976": ("W. Kabsch (1976). A solution for the best rotation to relate two sets of "
                   "vectors. Acta Crystallographica A32(5), 922-923.",
                   "https://doi.org/10.1107/S0567739476001873"),
    "umeyama1991": ("S. Umeyama (1991). Least-squares estimation of transformation parameters "
                    "between two point patterns. IEEE TPAMI 13(4), 376-380.",
                    "https://doi.org/10.1109/34.88573"),
    "besl1992": ("P. J. Besl and N. D. McKay (1992). A method for registration of 3-D shapes. "
                 "IEEE TPAMI 14(2), 239-256.", "https://doi.org/10.1109/34.121791"),
    "fischler1981": ("M. A. Fischler and R. C. Bolles (1981). Random sample consensus. "
                     "Communications of the ACM 24(6), 381-395.",
                     "https://doi.org/10.1145/358669.358692"),
    "lowe2004": ("D. G. Lowe (2004). Distinctive image features from scale-invariant keypoints. "
                 "IJCV 60(2), 91-110.", "https://doi.org/10.1023/B:VISI.0000029664.99615.94"),
    "rublee2011": ("E. Rublee, V. Rabaud, K. Konolige and G. Bradski (2011). ORB: an efficient "
                   "alternative to SIFT or SURF. ICCV 2011, 2564-2571.",
                   "https://doi.org/10.1109/ICCV.2011.6126544"),
    "bian2017": ("J. Bian, W.-Y. Lin, Y. Matsushita, S.-K. Yeung, T.-D. Nguyen and M.-M. Cheng "
                 "(2017). GMS: grid-based motion statistics for fast, ultra-robust feature "
                 "correspondence. CVPR 2017, 4181-4190.", "https://doi.org/10.1109/CVPR.2017.302"),
    "caron2021": ("M. Caron, H. Touvron, I. Misra, H. Jegou, J. Mairal, P. Bojanowski and "
                  "A. Joulin (2021). Emerging properties in self-supervised vision transformers "
                  "(DINO). ICCV 2021.", "https://arxiv.org/abs/2104.14294"),
    "dipalo2024": ("N. Di Palo and E. Johns (2024). DINOBot: robot manipulation via retrieval and "
                   "alignment with vision foundation models. ICRA 2024.",
                   "https://arxiv.org/abs/2402.13181"),
    "shoemake1985": ("K. Shoemake (1985). Animating rotation with quaternion curves. "
                     "SIGGRAPH 1985, 245-254.", "https://doi.org/10.1145/325165.325242"),
    "pybullet": ("E. Coumans and Y. Bai (2016-2021). PyBullet, a Python module for physics "
                 "simulation for games, robotics and machine learning.", "https://pybullet.org"),
    "tedrake2023": ("R. Tedrake (2023). Robotic Manipulation: perception, planning, and control "
                    "(course notes for MIT 6.421), chapter 3: monogram notation.",
                    "https://manipulation.csail.mit.edu/pick.html#monogram"),
    "opencv": ("OpenCV: Open Source Computer Vision Library, 4.x documentation.",
               "https://docs.opencv.org/4.x/"),
}

_SOLUTION = re.compile(r"<details>(.*?)</details>", re.S)
_FENCE = re.compile(r"```python\n(.*?)```", re.S)


def fast() -> bool:
    """Whether ``LITEBOT_FAST`` asks for the short version of a notebook.

    Unset, empty, ``0``, ``false``, ``no`` and ``off`` (any case) mean the full version;
    anything else (``1`` under ``make test``) the short one.
    """
    return os.environ.get(FAST_ENV, "").strip().lower() not in _OFF


def pick(full, short):
    """``short`` under :func:`fast`, else ``full``: ``SIZE = pick(1024, 256)``."""
    return short if fast() else full


def data_dir(*parts: str) -> Path:
    """The repository's ``data/`` folder (or a path inside it), wherever the notebook runs from.

    ``data_dir("demos")`` is the shipped corpus. The folder is found beside the ``litebot``
    package of a source checkout, so notebooks need no ``..`` paths.

    Raises
    ------
    FileNotFoundError
        When the package is not installed from a checkout that has ``data/``.
    """
    root = Path(__file__).resolve().parents[1] / "data"
    if not root.is_dir():
        raise FileNotFoundError(
            f"no data/ beside the litebot package ({root}); the tutorials need a clone of the "
            "repository installed with `make setup` (pip install -e .)")
    return root.joinpath(*parts)


def references(*keys: str) -> str:
    """A markdown list of the works named by ``keys`` (of :data:`REFERENCES`), each linked.

    Raises
    ------
    KeyError
        For a key that is not in :data:`REFERENCES`, naming the ones that are.
    """
    unknown = [k for k in keys if k not in REFERENCES]
    if unknown:
        raise KeyError(f"no reference {unknown}; known: {sorted(REFERENCES)}")
    return "\n".join(f"- {REFERENCES[k][0]} <{REFERENCES[k][1]}>" for k in keys)


def solutions(markdown: str) -> List[str]:
    """The fenced ``python`` blocks inside the ``<details>`` sections of one markdown cell."""
    return [code for block in _SOLUTION.findall(markdown) for code in _FENCE.findall(block)]


#: The cell tag :func:`with_solutions` gives the solution cells it inserts.
SOLUTION_TAG = "litebot-solution"


def with_solutions(nb):
    """A copy of the notebook ``nb`` with each exercise's solution inserted as a code cell
    right after the markdown cell that hides it, so that executing the copy runs every
    solution's ``assert`` where a reader would paste it.

    Parameters
    ----------
    nb : nbformat.NotebookNode
        A notebook as ``nbformat.read(path, as_version=4)`` gives it (left unchanged).

    Returns
    -------
    nbformat.NotebookNode
        The copy. Each inserted cell is tagged :data:`SOLUTION_TAG` (its ``metadata.tags``), so
        :func:`without_solutions` can take the cells out again after the copy ran.

    Examples
    --------
    >>> import nbformat
    >>> nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell(
    ...     "Exercise.\\n<details><summary>Solution</summary>\\n\\n```python\\nassert 1 + 1 == 2\\n```\\n</details>")])
    >>> [c.cell_type for c in with_solutions(nb).cells], len(nb.cells)
    (['markdown', 'code'], 1)
    """
    import copy

    import nbformat

    out = copy.deepcopy(nb)
    cells = []
    for cell in out.cells:
        cells.append(cell)
        if cell.cell_type == "markdown":
            source = cell.source if isinstance(cell.source, str) else "".join(cell.source)
            for code in solutions(source):
                inserted = nbformat.v4.new_code_cell(code)
                inserted.metadata["tags"] = [SOLUTION_TAG]
                cells.append(inserted)
    out.cells = cells
    return out


def without_solutions(nb):
    """A copy of ``nb`` without the cells :func:`with_solutions` inserted (tagged
    :data:`SOLUTION_TAG`); every other cell, outputs included, is kept as it is."""
    import copy

    out = copy.deepcopy(nb)
    out.cells = [c for c in out.cells if SOLUTION_TAG not in c.get("metadata", {}).get("tags", [])]
    return out
