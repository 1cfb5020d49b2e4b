"""Every tutorial notebook: committed clean, written to the series' standard, and executed headless
from top to bottom with each exercise's hidden solution run where it stands.

Notebooks end with assert cells on what they teach, and every solution checks itself with an
assert, so executing them here means something. ``LITEBOT_FAST=1`` (set by ``make test``) shrinks
their loops. Under ``make test`` the execution is JupyterLab's, in ``tests/test_browser.py``
(``LITEBOT_NOTEBOOKS_IN_BROWSER=1``); run this file alone to execute them headless.

The standard (issue 16), checked by :func:`test_written_to_the_standard`:

- the first cell says what you will learn, the prerequisites and the runtime;
- two or more exercises, each with a solution in ``<details>`` holding a ``python`` block with an
  ``assert`` (:func:`litebot.tutorial.solutions`);
- a "Try this" cell beside every panel (a code cell calling a ``*_panel(`` function);
- a summary and a references list with links;
- the fast flag read through :func:`litebot.tutorial.fast`, and ``data/`` found by
  :func:`litebot.tutorial.data_dir`, never by a ``..`` path.
"""

import json
import os
from pathlib import Path

import re

import nbformat
import pytest
from nbclient import NotebookClient

from litebot.tutorial import solutions, with_solutions

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))
IDS = [nb.name for nb in NOTEBOOKS]

#: ``LITEBOT_NOTEBOOKS_IN_BROWSER=1`` (``make test`` sets it) hands the execution to
#: ``tests/test_browser.py``, which runs the same notebooks, solutions included, in JupyterLab:
#: each notebook then runs once per ``make test``, not twice. That test fails, rather than skips,
#: when it cannot run with the flag set, so no notebook goes unexecuted.
IN_BROWSER = os.environ.get("LITEBOT_NOTEBOOKS_IN_BROWSER") == "1"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_committed_without_outputs_and_with_kernelspec(path):
    nb = json.loads(path.read_text())
    dirty = [i for i, c in enumerate(nb["cells"])
             if c["cell_type"] == "code" and (c.get("outputs") or c.get("execution_count"))]
    assert not dirty, f"{path.name}: cells {dirty} carry outputs; strip them before committing"
    assert nb["metadata"].get("kernelspec", {}).get("name") == "python3", \
        f"{path.name}: needs a python3 kernelspec, else JupyterLab asks for a kernel"
    assert path.name[:2].isdigit() and path.name[2] == "_", f"{path.name}: name notebooks NN_topic.ipynb"


def _text(cell):
    return cell["source"] if isinstance(cell["source"], str) else "".join(cell["source"])


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_written_to_the_standard(path):
    nb = nbformat.read(path, as_version=4)
    cells = nb.cells
    md = [_text(c) for c in cells if c["cell_type"] == "markdown"]
    top = _text(cells[0]).lower() if cells and cells[0]["cell_type"] == "markdown" else ""
    for words in ("you will learn", "prerequisites", "runtime"):
        assert words in top, f"{path.name}: the first cell must say {words!r}"
    assert "litebot_fast" in top, f"{path.name}: the runtime must be given with and without LITEBOT_FAST"
    solved = [code for text in md for code in solutions(text)]
    assert len(solved) >= 2, f"{path.name}: needs two or more exercises with <details> solutions"
    assert all("assert" in code for code in solved), \
        f"{path.name}: every solution checks itself with an assert"
    for i, cell in enumerate(cells):
        if cell["cell_type"] == "code" and re.search(r"\w+_panel\(", _text(cell)):
            near = [_text(c) for c in cells[max(0, i - 2):i + 3] if c["cell_type"] == "markdown"]
            assert any("try this" in t.lower() for t in near), \
                f"{path.name}: cell {i} shows a panel with no 'Try this' cell beside it"
    assert any(re.search(r"^#+ .*summary", t, re.I | re.M) for t in md), f"{path.name}: no summary"
    refs = [t for t in md if re.search(r"^#+ .*references", t, re.I | re.M)]
    assert refs and re.search(r"https?://", refs[-1]), f"{path.name}: no references list with links"
    code = "\n".join(_text(c) for c in cells if c["cell_type"] == "code")
    assert "LITEBOT_FAST" not in code, f"{path.name}: read the fast flag with litebot.tutorial.fast()"
    assert not re.search(r"[\"']\.\.[/\"']", code), \
        f"{path.name}: find data/ with litebot.tutorial.data_dir(), not a '..' path"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_notebook_runs(path, tmp_path):
    if IN_BROWSER:
        pytest.skip("LITEBOT_NOTEBOOKS_IN_BROWSER=1: executed, solutions included, by "
                    "tests/test_browser.py (make test-browser)")
    nb = with_solutions(nbformat.read(path, as_version=4))
    env_before = os.environ.get("LITEBOT_FAST")
    os.environ["LITEBOT_FAST"] = "1"
    try:
        client = NotebookClient(nb, timeout=600, kernel_name="python3",
                                resources={"metadata": {"path": str(path.parent)}})
        client.execute()
    finally:
        if env_before is None:
            os.environ.pop("LITEBOT_FAST", None)
        else:
            os.environ["LITEBOT_FAST"] = env_before
    code = [c for c in nb.cells if c["cell_type"] == "code" and c["source"].strip()]
    assert code and "assert" in code[-1]["source"], \
        f"{path.name}: a notebook ends with asserts on what it teaches"
