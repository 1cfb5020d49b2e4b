"""Every tutorial notebook: committed clean, and executed headless from top to bottom.

Notebooks end with assert cells on what they teach, so executing them here means something.
``LITEBOT_FAST=1`` (set by ``make test``) shrinks their loops.
"""

import json
import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("*.ipynb"))
IDS = [nb.name for nb in NOTEBOOKS]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_committed_without_outputs_and_with_kernelspec(path):
    nb = json.loads(path.read_text())
    dirty = [i for i, c in enumerate(nb["cells"])
             if c["cell_type"] == "code" and (c.get("outputs") or c.get("execution_count"))]
    assert not dirty, f"{path.name}: cells {dirty} carry outputs; strip them before committing"
    assert nb["metadata"].get("kernelspec", {}).get("name") == "python3", \
        f"{path.name}: needs a python3 kernelspec, else JupyterLab asks for a kernel"
    assert path.name[:2].isdigit() and path.name[2] == "_", f"{path.name}: name notebooks NN_topic.ipynb"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_notebook_runs(path, tmp_path):
    nb = nbformat.read(path, as_version=4)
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
