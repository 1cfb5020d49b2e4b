"""The book builder (scripts/book.py, ``make book``) on tiny synthetic notebooks, never the real ones.

One chapter is executed in full within the budget, one is stopped at the budget and run again under
``LITEBOT_FAST=1``, and already-executed notebooks are converted without a kernel. Each page must
link back to the contents, say how it was executed, embed its figures (the panels' too) and keep
the exercises' solutions folded in ``<details>``.
"""

import base64
import importlib.util
import io
import json
import re
import sys
from pathlib import Path

import nbformat
import pytest

BUDGET_S = 25.0  # for both chapters' full runs; the tiny one takes a few seconds
BOOK_PY = Path(__file__).resolve().parents[1] / "scripts" / "book.py"


def _load():
    """scripts/book.py as a module (its dataclass needs it in sys.modules while it loads)."""
    spec = importlib.util.spec_from_file_location("litebot_book", BOOK_PY)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)
    spec.loader.exec_module(module)
    return sys.modules[spec.name]


book = _load()

SOLUTION = "<details><summary>Solution</summary>\n\n```python\nanswer = 6 * 7\nassert answer == 42\n```\n</details>"


def _notebook(*cells):
    nb = nbformat.v4.new_notebook()
    nb.metadata.kernelspec = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.cells = list(cells)
    return nb


def _chapter(sleep_in_full=0.0):
    """A chapter with a figure, a panel (a disabled slider, an image, a readout) and an exercise."""
    md, code = nbformat.v4.new_markdown_cell, nbformat.v4.new_code_cell
    return _notebook(
        md("# 00 · A tiny chapter\n\nYou will learn nothing."),
        code("import time\nimport matplotlib.pyplot as plt\nfrom litebot.tutorial import fast\n"
             "print('LITEBOT_FAST is', fast())\n"
             f"if not fast():\n    time.sleep({sleep_in_full})\n"
             "plt.figure(figsize=(2, 2)); plt.plot([0, 1], [1, 0]); plt.show()"),
        code("import io\nimport ipywidgets as w\nfrom matplotlib.figure import Figure\n"
             "fig = Figure(figsize=(1, 1)); fig.add_subplot().plot([1, 2])\n"
             "png = io.BytesIO(); fig.savefig(png, format='png')\n"
             "w.VBox([w.FloatSlider(value=0.5, description='ratio', disabled=True),\n"
             "        w.Image(value=png.getvalue(), format='png'), w.HTML('<b>42 matches</b>')])"),
        md("## Exercise\n\nMultiply six by seven.\n\n" + SOLUTION),
        code("assert True"))


def _picture(fmt="PNG"):
    from PIL import Image
    buf = io.BytesIO()
    Image.new("RGB", (4, 4), (200, 30, 30)).save(buf, format=fmt)
    return base64.b64encode(buf.getvalue()).decode()


def _img_srcs(page):
    return re.findall(r'<img[^>]*src="(data:image/[^"]+)"', page)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Two chapters executed by the builder: one fits the budget, one overruns it."""
    root = tmp_path_factory.mktemp("book")
    src = root / "notebooks"
    src.mkdir()
    nbformat.write(_chapter(), src / "00_tiny.ipynb")
    nbformat.write(_chapter(sleep_in_full=120), src / "01_slow.ipynb")
    out = root / "book"
    logs = []
    # The first chapter's full run takes a few seconds (a kernel's start); the second sleeps past
    # what is left of the budget and must be stopped. The budget is what that stop costs.
    chapters = book.build([src], out, budget_s=BUDGET_S, log=logs.append)
    return out, {c.name: c for c in chapters}, logs, src


def test_index_links_every_chapter_and_says_its_mode(built):
    out, chapters, _, _ = built
    index = (out / "index.html").read_text()
    assert re.findall(r'href="([^"]+\.html)"', index) == ["00_tiny.html", "01_slow.html"]
    assert all((out / page).is_file() for page in ("00_tiny.html", "01_slow.html"))
    modes = re.findall(r'class="litebot-book-mode" data-mode="(\w+)"', index)
    assert modes == ["full", "fast"], index
    assert "in full (LITEBOT_FAST=0)" in index and "short (LITEBOT_FAST=1)" in index
    assert "00 · A tiny chapter" in index


def test_full_run_within_the_budget(built):
    out, chapters, _, _ = built
    tiny = chapters["00_tiny"]
    assert tiny.mode == "full" and tiny.error is None and tiny.full_seconds == tiny.seconds
    page = (out / "00_tiny.html").read_text()
    assert 'class="litebot-book-mode" data-mode="full"' in page and "executed in full (LITEBOT_FAST=0)" in page
    assert "LITEBOT_FAST is False" in page  # what the kernel saw
    assert 'href="index.html"' in page and 'href="01_slow.html"' in page


def test_overrun_is_stopped_and_run_short(built):
    out, chapters, _, _ = built
    slow = chapters["01_slow"]
    assert slow.mode == "fast" and slow.error is None
    assert slow.full_seconds is None and slow.full_over_s is not None and slow.full_over_s < BUDGET_S
    assert "stopped" in slow.note
    page = (out / "01_slow.html").read_text()
    assert 'class="litebot-book-mode" data-mode="fast"' in page and "short (LITEBOT_FAST=1)" in page and "stopped" in page
    assert "LITEBOT_FAST is True" in page


def test_figures_and_panels_are_embedded(built):
    out, chapters, _, _ = built
    page = (out / "00_tiny.html").read_text()
    srcs = _img_srcs(page)
    assert len(srcs) >= 2 and all(len(s) > 100 for s in srcs), "the plot and the panel's image"
    assert chapters["00_tiny"].figures == len(srcs)
    assert chapters["00_tiny"].panels == chapters["00_tiny"].panels_drawn == 1
    panel = page[page.index('<div class="litebot-panel">'):]
    assert "live kernel" in panel and "make lab" in panel
    assert "<b>42 matches</b>" in panel and "ratio = <b>0.5</b> (disabled)" in panel
    assert re.search(r'<img[^>]*litebot-panel-image[^>]*src="data:image/png;base64,', panel)
    # No widget manager from a CDN: the panel is drawn in the page itself.
    assert "html-manager" not in page and "widget-state+json" not in page


def test_solutions_stay_folded(built):
    out, _, _, _ = built
    page = (out / "00_tiny.html").read_text()
    blocks = re.findall(r"<details[^>]*>(.*?)</details>", page, re.S)
    assert len(blocks) == 1 and "Solution" in blocks[0]
    assert "assert" in blocks[0] and "42" in blocks[0], "the solution's code is inside <details>"
    assert not re.search(r"<details[^>]*\bopen\b", page)


def test_the_record_spares_a_full_run_that_cannot_fit(built, tmp_path):
    out, _, _, src = built
    record = json.loads((out / "build.json").read_text())
    slow = [c for c in record["chapters"] if c["name"] == "01_slow"][0]
    assert slow["full_over_s"] is not None
    logs = []
    # Same cells and a smaller budget: the slow chapter goes straight to the short run.
    chapters = book.build([src / "01_slow.ipynb"], out, budget_s=slow["full_over_s"], log=logs.append)
    assert chapters[0].mode == "fast" and "its last full run was stopped" in chapters[0].note
    assert not any("full run (LITEBOT_FAST=0)" in line for line in logs)


def test_no_execute_converts_as_given(tmp_path):
    src = tmp_path / "executed"
    src.mkdir()
    shown = nbformat.v4.new_code_cell("plot()", execution_count=1, outputs=[
        nbformat.v4.new_output("display_data", data={"image/png": _picture(), "text/plain": "<Figure>"}),
        # IPython.display.Image of a GIF (notebook 00's run): nbconvert alone shows its text repr.
        nbformat.v4.new_output("display_data", data={"image/gif": _picture("GIF"),
                                                      "text/plain": "<IPython.core.display.Image object>"})])
    panel = nbformat.v4.new_code_cell("panel()", execution_count=2, outputs=[
        nbformat.v4.new_output("display_data", data={
            book.WIDGET_VIEW: {"model_id": "abc", "version_major": 2, "version_minor": 0},
            "text/plain": "VBox(...)"})])
    md = nbformat.v4.new_markdown_cell
    nbformat.write(_notebook(md("# 00 · Given\n\n" + SOLUTION), shown, panel), src / "00_given.ipynb")
    nbformat.write(_notebook(md("# 01 · Never run"), nbformat.v4.new_code_cell("x = 1")),
                   src / "01_unrun.ipynb")
    failed = nbformat.v4.new_code_cell("1 / 0", execution_count=1, outputs=[
        nbformat.v4.new_output("error", ename="ZeroDivisionError", evalue="division by zero", traceback=[])])
    nbformat.write(_notebook(md("# 02 · Broken"), failed), src / "02_broken.ipynb")
    out = tmp_path / "book"
    status = book.main([str(src), "--out", str(out), "--no-execute", "--executed-as", "fast"])
    assert status == 1, "a chapter that raised fails the build, once the book is written"
    index = (out / "index.html").read_text()
    assert re.findall(r'class="litebot-book-mode" data-mode="(\w+)"', index) == ["fast", "none", "fast"]
    assert "not executed" in index and "ZeroDivisionError" in index
    page = (out / "00_given.html").read_text()
    srcs = _img_srcs(page)
    assert len(srcs) == 2 and srcs[1].startswith("data:image/gif;base64,") and "short (LITEBOT_FAST=1)" in page
    assert "IPython.core.display.Image object" not in page
    # A panel whose widget state was not saved: the note alone, no broken drawing.
    assert "needs a live kernel" in page and "drawn as it was left" not in page
    assert "answer" in re.findall(r"<details[^>]*>(.*?)</details>", page, re.S)[0]


def test_a_rebuild_drops_only_its_own_old_pages(tmp_path):
    src, out = tmp_path / "nb", tmp_path / "book"
    src.mkdir()
    md = nbformat.v4.new_markdown_cell
    for name in ("00_kept", "01_gone"):
        nbformat.write(_notebook(md(f"# {name}")), src / f"{name}.ipynb")
    book.build([src], out, execute_notebooks=False, log=lambda *_: None)
    (out / "notes.html").write_text("not the book's")
    (src / "01_gone.ipynb").unlink()
    book.build([src], out, execute_notebooks=False, log=lambda *_: None)
    assert sorted(p.name for p in out.glob("*.html")) == ["00_kept.html", "index.html", "notes.html"]
