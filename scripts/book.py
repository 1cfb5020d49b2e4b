"""The tutorial notebooks as a static HTML book: ``make book``, or ``python scripts/book.py``.

Every ``notebooks/*.ipynb`` is executed and converted with nbconvert into one page of ``out/book/``,
beside an ``index.html`` contents page that links them all. Each chapter says how it was executed:

- in full (``LITEBOT_FAST=0``) while the full runs together fit in a budget of
  :data:`BUDGET_S` seconds (10 minutes). Chapters are tried in order; a full run that would
  overrun what is left of the budget is stopped, and the chapter runs again under
  ``LITEBOT_FAST=1``, the short version that ``make test`` runs. ``build.json`` beside the pages
  records each chapter's full runtime (or the time after which it was stopped), so the next build
  does not start a full run that cannot fit;
- with ``--no-execute``, as the notebooks were given (already executed, say by the browser test,
  which names their mode with ``--executed-as``).

Figures are embedded in the pages, so a reader browses them without running anything. An
ipywidgets panel cannot move without a kernel: a page shows the panel as the notebook left it when
it was executed (its images, readouts and the values of its controls, from the widget state that
execution stores), under a note that moving its controls needs JupyterLab (``make lab``). The
exercises' solutions stay folded in their ``<details>`` blocks.

``python scripts/book.py --help`` lists the options. The notebooks' kernels import the ``litebot``
that the environment has (the checkout's, installed by ``make setup``).
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import datetime as _dt
import hashlib
import html
import json
import os
import re
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Dict, List, Optional, Sequence

REPO = Path(__file__).resolve().parents[1]
BUDGET_S = 600.0  #: seconds that the full (LITEBOT_FAST=0) runs may take together
CELL_TIMEOUT_S = 600  #: seconds one cell may run in the short mode (as in tests/test_notebooks.py)
FULL, FAST, GIVEN = "full", "fast", "given"
MODE_LABEL = {FULL: "in full (LITEBOT_FAST=0)", FAST: "short (LITEBOT_FAST=1)"}
WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"
WIDGET_STATE = "application/vnd.jupyter.widget-state+json"
IMAGE_TYPES = ("image/png", "image/jpeg", "image/svg+xml", "image/gif")
# Pictures nbconvert's HTML template does not show (it falls back to their text repr).
OTHER_PICTURES = ("image/gif", "image/webp")
LIVE_NOTE = ("An interactive panel. Moving its controls needs a live kernel: open the notebook in "
             "JupyterLab (<code>make lab</code>) and run it.")


@dataclass
class Chapter:
    """One notebook of the book, as it was executed and converted.

    Attributes
    ----------
    name : str
        The notebook's stem, ``"05_matching_and_gms"``; the page is ``name + ".html"``.
    title : str
        The first heading of its first cell.
    mode : str
        ``"full"`` (``LITEBOT_FAST=0``), ``"fast"`` (``LITEBOT_FAST=1``) or, for a notebook given
        unexecuted to ``--no-execute``, ``"none"``.
    seconds : float or None
        Wall time of the execution shown on the page (None when not executed here).
    note : str
        Why it ran in this mode (empty for a full run that fitted).
    error : str or None
        ``"cell 12: ValueError: ..."`` when a cell raised during the execution shown.
    figures : int
        Images on the page, panels' included.
    panels : int
        Widget outputs; ``panels_drawn`` of them could be drawn from a stored widget state.
    panels_drawn : int
    sha : str
        Digest of the notebook's cells as committed, so a recorded full runtime is reused only
        for the same notebook.
    full_seconds : float or None
        The last complete full run's wall time.
    full_over_s : float or None
        A full run stopped after this many seconds, unfinished.
    full_spent_s : float
        Seconds this build spent on the chapter's full run, finished or not.
    """

    name: str
    title: str
    mode: str
    seconds: Optional[float] = None
    note: str = ""
    error: Optional[str] = None
    figures: int = 0
    panels: int = 0
    panels_drawn: int = 0
    sha: str = ""
    full_seconds: Optional[float] = None
    full_over_s: Optional[float] = None
    full_spent_s: float = 0.0

    @property
    def page(self) -> str:
        return f"{self.name}.html"

    def mode_text(self) -> str:
        """How the page says it was executed: ``"executed short (LITEBOT_FAST=1) in 12 s"``."""
        if self.mode == "none":
            return "not executed: no outputs"
        text = "executed " + MODE_LABEL[self.mode]
        if self.seconds is not None:
            text += f" in {self.seconds:.0f} s"
        return text


# --- execution -----------------------------------------------------------------------------------

def _kernel_env(fast: bool) -> Dict[str, str]:
    env = dict(os.environ, LITEBOT_FAST="1" if fast else "0", PYTHONDONTWRITEBYTECODE="1")
    # The test suite's Agg backend would keep every figure out of the outputs; a reader wants inline.
    env.pop("MPLBACKEND", None)
    return env


def execute(nb, cwd: Path, fast: bool, budget_s: Optional[float] = None):
    """Run every cell of ``nb`` in a fresh python3 kernel, in place, within ``budget_s`` seconds.

    Parameters
    ----------
    nb : nbformat.NotebookNode
        Executed in place: outputs and the widget state (``metadata.widgets``) are stored in it.
    cwd : Path
        The kernel's working directory (the notebook's folder).
    fast : bool
        ``LITEBOT_FAST=1`` for the kernel when True, ``LITEBOT_FAST=0`` when False.
    budget_s : float, optional
        Wall-clock limit for the whole notebook; None for none (each cell then has
        :data:`CELL_TIMEOUT_S`).

    Returns
    -------
    seconds : float
        Wall time of the execution.
    error : str or None
        ``"cell N: Name: message"`` for the cell that raised; the cells after it are left unrun.

    Raises
    ------
    TimeoutError
        When ``budget_s`` ran out; the kernel is shut down before it is raised.
    """
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, DeadKernelError

    client = NotebookClient(nb, timeout=None if budget_s is not None else CELL_TIMEOUT_S,
                            kernel_name="python3", store_widget_state=True,
                            resources={"metadata": {"path": str(cwd)}})
    start = time.monotonic()
    error = None

    async def run():
        task = asyncio.ensure_future(client.async_execute(env=_kernel_env(fast)))
        done, _ = await asyncio.wait({task}, timeout=budget_s)
        if done:
            return task.result()
        # Interrupted, the cell stops with a KeyboardInterrupt and nbclient shuts its kernel
        # down; a cell deaf to it is cancelled (nbclient then says its kernel died).
        try:
            await client.km.interrupt_kernel()
            await asyncio.wait({task}, timeout=10)
        except Exception:
            pass
        task.cancel()
        try:
            await task
        except BaseException:
            pass
        raise TimeoutError(f"still running after {budget_s:.0f} s")

    try:
        _run(run)
    except CellExecutionError as exc:
        error = _first_error(nb) or f"{exc.ename}: {exc.evalue}"
    except DeadKernelError as exc:
        error = f"the kernel died ({exc}) after {_ran(nb)} code cells"
    return time.monotonic() - start, error


def _run(coroutine_function):
    """``asyncio.run`` it, in a thread of its own where this thread already runs an event loop
    (Playwright's sync API does, in the browser test; so does a notebook)."""
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return asyncio.run(coroutine_function())
    outcome = {}

    def target():
        try:
            outcome["value"] = asyncio.run(coroutine_function())
        except BaseException as exc:  # re-raised in the caller's thread
            outcome["error"] = exc

    thread = threading.Thread(target=target, name="litebot-book-execute")
    thread.start()
    thread.join()
    if "error" in outcome:
        raise outcome["error"]
    return outcome.get("value")


def _first_error(nb) -> Optional[str]:
    for i, cell in enumerate(nb.cells):
        for out in cell.get("outputs", []) if cell.cell_type == "code" else []:
            if out.get("output_type") == "error":
                return f"cell {i}: {out.get('ename')}: {out.get('evalue')}"
    return None


def _ran(nb) -> int:
    return sum(1 for c in nb.cells if c.cell_type == "code" and c.get("execution_count"))


def _sha(nb) -> str:
    cells = [[c.cell_type, c.source] for c in nb.cells]
    return hashlib.sha256(json.dumps(cells).encode()).hexdigest()[:16]


def _executed(nb) -> bool:
    return any(c.cell_type == "code" and (c.get("execution_count") or c.get("outputs")) for c in nb.cells)


def run_chapter(nb, path: Path, left_s: float, record: Optional[Chapter] = None,
                budget_s: float = BUDGET_S, log=print):
    """Execute one notebook as the book does: in full if it can fit in ``left_s``, else short.

    ``record`` is the chapter as the previous build left it (its full runtime is trusted only for
    the same cells); ``budget_s`` is the whole budget, for the page's note.

    Returns the :class:`Chapter` (its ``seconds`` is the time of the execution shown; a stopped
    full run's time is in ``full_over_s``). ``nb`` ends up holding the outputs of that execution.
    """
    import nbformat

    chapter = Chapter(name=path.stem, title=title_of(nb, path.stem), mode=FULL, sha=_sha(nb))
    known = record if record is not None and record.sha == chapter.sha else None
    if known is not None:
        chapter.full_seconds, chapter.full_over_s = known.full_seconds, known.full_over_s
    need = known.full_seconds or known.full_over_s if known is not None else None
    if need is not None and need >= left_s:
        chapter.note = (f"its last full run {'took' if known.full_seconds else 'was stopped after'} "
                        f"{need:.0f} s, more than the {max(left_s, 0):.0f} s left of the "
                        f"{budget_s:.0f} s budget for full runs")
    elif left_s <= 0:
        chapter.note = f"the {budget_s:.0f} s budget for full runs was spent"
    else:
        full = nbformat.from_dict(json.loads(json.dumps(nb)))
        log(f"book: {path.name}: full run (LITEBOT_FAST=0), at most {left_s:.0f} s")
        started = time.monotonic()
        try:
            seconds, error = execute(full, path.parent, fast=False, budget_s=left_s)
        except TimeoutError:
            # Stopping the kernel takes a little past the budget; the next chapters pay for it.
            chapter.full_seconds, chapter.full_over_s = None, left_s
            chapter.full_spent_s = time.monotonic() - started
            chapter.note = (f"its full run was stopped after {left_s:.0f} s, the time left of the "
                            f"{budget_s:.0f} s budget for full runs")
        else:
            chapter.full_seconds, chapter.full_over_s, chapter.full_spent_s = seconds, None, seconds
            if error is None:
                nb.cells, nb.metadata = full.cells, full.metadata
                chapter.seconds = seconds
                return chapter
            chapter.note = f"its full run failed ({error})"
            chapter.error = f"full run: {error}"
    chapter.mode = FAST
    log(f"book: {path.name}: short run (LITEBOT_FAST=1): {chapter.note}")
    chapter.seconds, error = execute(nb, path.parent, fast=True)
    if error is not None:
        chapter.error = "; ".join(filter(None, [chapter.error, error]))
    return chapter


# --- panels drawn without a kernel ---------------------------------------------------------------

def _model_id(ref) -> Optional[str]:
    return ref[len("IPY_MODEL_"):] if isinstance(ref, str) and ref.startswith("IPY_MODEL_") else None


def _buffer(model: dict, key: str) -> Optional[bytes]:
    for buf in model.get("buffers", []):
        if list(buf.get("path", [])) == [key]:
            data = buf.get("data", "")
            return base64.b64decode(data) if buf.get("encoding", "base64") == "base64" else data.encode()
    value = model.get("state", {}).get(key)
    return base64.b64decode(value) if isinstance(value, str) and value else None


def _option(state: dict, index_key: str = "index"):
    labels, index = state.get("_options_labels") or [], state.get(index_key)
    if isinstance(index, int) and 0 <= index < len(labels):
        return labels[index]
    if isinstance(index, (list, tuple)):
        return ", ".join(str(labels[i]) for i in index if isinstance(i, int) and 0 <= i < len(labels))
    return state.get("value")


def _output_html(out: dict, models: dict, seen: set) -> str:
    data = out.get("data", {})
    if WIDGET_VIEW in data:  # a widget displayed inside an Output widget
        return _draw(data[WIDGET_VIEW].get("model_id", ""), models, seen)
    for mime in ("image/png", "image/jpeg"):
        if mime in data:
            src = "".join(data[mime]).replace("\n", "")
            return f'<img alt="figure" src="data:{mime};base64,{src}">'
    if "image/svg+xml" in data:
        return "".join(data["image/svg+xml"])
    if "text/html" in data:
        return "".join(data["text/html"])
    text = out.get("text") if out.get("output_type") == "stream" else data.get("text/plain")
    return f"<pre>{html.escape(''.join(text))}</pre>" if text else ""


def _draw(model_id: str, models: dict, seen: set) -> str:
    """HTML for one widget model and its children, from a stored widget state."""
    if model_id in seen or model_id not in models:
        return ""
    seen.add(model_id)
    model = models[model_id]
    name, state = model.get("model_name", ""), model.get("state", {})
    desc = html.escape(str(state.get("description") or ""))
    children = [_model_id(ref) for ref in state.get("children", [])]
    if children and any(children):
        inner = "".join(_draw(c, models, seen) for c in children if c)
        row = name in ("HBoxModel", "GridBoxModel")
        return f'<div class="litebot-box" style="flex-direction:{"row" if row else "column"}">{inner}</div>'
    if name == "ImageModel":
        data = _buffer(model, "value")
        if not data:
            return ""
        fmt = state.get("format", "png")
        mime = "image/svg+xml" if fmt == "svg+xml" else f"image/{fmt}"
        size = "".join(f' {k}="{html.escape(str(state[k]))}"' for k in ("width", "height") if state.get(k))
        return (f'<img class="litebot-panel-image" alt="{desc or "panel image"}"{size} '
                f'src="data:{mime};base64,{base64.b64encode(data).decode()}">')
    if name in ("HTMLModel", "HTMLMathModel"):
        return f'<div class="litebot-readout">{state.get("value", "")}</div>'
    if name == "LabelModel":
        return f'<div class="litebot-readout">{html.escape(str(state.get("value", "")))}</div>'
    if name == "OutputModel":
        return "".join(_output_html(out, models, seen) for out in state.get("outputs", []))
    if name == "ButtonModel":
        return f"<button disabled>{desc}</button>"
    if "value" in state or "index" in state:
        if name.startswith("Selection") or name in ("DropdownModel", "RadioButtonsModel",
                                                    "ToggleButtonsModel", "SelectModel"):
            value = _option(state)
        else:
            value = state.get("value")
        if isinstance(value, float):
            value = f"{value:.4g}"
        elif isinstance(value, (list, tuple)):
            value = " – ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in value)
        off = " (disabled)" if state.get("disabled") else ""
        return (f'<span class="litebot-control">{desc or "value"} = '
                f'<b>{html.escape(str(value))}</b>{off}</span>')
    return ""


def draw_panels(nb) -> tuple:
    """Replace each widget output of ``nb`` by static HTML, in place; drop the widget state.

    A panel whose model is in ``nb.metadata.widgets`` (stored by the execution) is drawn as it was
    left: its images, readouts and controls' values, under a note that moving the controls needs a
    kernel. Without a stored state only the note is shown.

    Returns
    -------
    panels, drawn : int
        Widget outputs found, and how many of them could be drawn from a stored state.
    """
    state = nb.metadata.get("widgets", {}).get(WIDGET_STATE, {}).get("state", {})
    panels = drawn = 0
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        for i, out in enumerate(cell.get("outputs", [])):
            view = out.get("data", {}).get(WIDGET_VIEW)
            if view is None:
                continue
            panels += 1
            body = _draw(view.get("model_id", ""), state, set())
            if body:
                drawn += 1
                note = LIVE_NOTE.replace("An interactive panel.",
                                         "An interactive panel, drawn as it was left when the "
                                         "notebook was executed.")
            else:
                note = LIVE_NOTE
            cell.outputs[i] = {"output_type": "display_data", "metadata": {},
                               "data": {"text/html": f'<div class="litebot-panel"><p class="'
                                                     f'litebot-panel-note">{note}</p>{body}</div>'}}
    nb.metadata.pop("widgets", None)  # else the page would load the widget manager from a CDN
    return panels, drawn


def show_pictures(nb) -> None:
    """Give each GIF (or WebP) output of ``nb`` an HTML ``<img>``, which nbconvert then shows."""
    for cell in nb.cells:
        for out in cell.get("outputs", []) if cell.cell_type == "code" else []:
            data = out.get("data", {})
            mime = next((m for m in OTHER_PICTURES if m in data), None)
            if mime is not None and "text/html" not in data:
                src = "".join(data[mime]).replace("\n", "")
                data["text/html"] = f'<img alt="figure" src="data:{mime};base64,{src}">'


def count_figures(nb) -> int:
    """Images that ``nb``'s outputs show on the page, the ones inside drawn panels included."""
    count = 0
    for cell in nb.cells:
        for out in cell.get("outputs", []) if cell.cell_type == "code" else []:
            data = out.get("data", {})
            if "text/html" in data:  # the page shows it before any picture of the same output
                count += "".join(data["text/html"]).count("<img")
            else:
                count += any(m in data for m in IMAGE_TYPES)
    return count


# --- pages ---------------------------------------------------------------------------------------

def title_of(nb, default: str) -> str:
    """The first markdown heading of ``nb``'s first cell, without its ``#``."""
    if nb.cells and nb.cells[0].cell_type == "markdown":
        for line in nb.cells[0].source.splitlines():
            if line.startswith("#"):
                return line.lstrip("#").strip()
    return default


_CSS = """
.litebot-book-bar { font: 14px/1.5 system-ui, sans-serif; margin: 0 0 1em; padding: .6em 1em;
  border: 1px solid #ccd; border-radius: 6px; background: #f5f7fb; }
.litebot-book-bar nav a { margin-right: 1.2em; }
.litebot-book-mode[data-mode="fast"] { color: #8a4b00; }
.litebot-book-error { color: #b00020; }
.litebot-panel { border: 1px dashed #99a; border-radius: 6px; padding: .5em; margin: .3em 0; }
.litebot-panel-note { font-style: italic; color: #555; margin: 0 0 .4em; }
.litebot-box { display: flex; flex-wrap: wrap; gap: .4em; align-items: flex-start; }
.litebot-control { display: inline-block; margin-right: 1em; font-family: monospace; }
.litebot-panel img { max-width: 100%; }
"""


def _bar(chapter: Chapter, prev: Optional[Chapter], nxt: Optional[Chapter]) -> str:
    links = ['<a href="index.html">Contents</a>']
    if prev is not None:
        links.append(f'<a href="{prev.page}" rel="prev">← {html.escape(prev.title)}</a>')
    if nxt is not None:
        links.append(f'<a href="{nxt.page}" rel="next">{html.escape(nxt.title)} →</a>')
    mode = html.escape(chapter.mode_text()) + (f": {html.escape(chapter.note)}" if chapter.note else "")
    error = (f'<p class="litebot-book-error">Execution error: {html.escape(chapter.error)}</p>'
             if chapter.error else "")
    return (f'<div class="litebot-book-bar"><nav>{" ".join(links)}</nav>'
            f'<p class="litebot-book-mode" data-mode="{chapter.mode}">This chapter was {mode}.</p>'
            f'{error}</div>')


def chapter_html(nb, chapter: Chapter, source_dir: Path, prev=None, nxt=None) -> str:
    """``nb`` (executed, panels drawn) as one self-contained HTML page with a navigation bar."""
    from nbconvert import HTMLExporter

    # Not embed_images: it parses each HTML block alone, which closes a <details> before its
    # solution's code (the notebooks' markdown has no images to embed; their figures are outputs).
    exporter = HTMLExporter(template_name="lab", embed_images=False)
    body, _ = exporter.from_notebook_node(
        nb, resources={"metadata": {"name": chapter.title, "path": str(source_dir)}})
    body = body.replace("</head>", f"<style>{_CSS}</style>\n</head>", 1)
    bar = _bar(chapter, prev, nxt)
    if "<main>" in body:
        return body.replace("<main>", "<main>\n" + bar, 1)
    return re.sub(r"(<body[^>]*>)", lambda m: m.group(1) + bar, body, count=1)


def _commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=10)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def index_html(chapters: Sequence[Chapter], built: str, how: str) -> str:
    """The contents page: one row per chapter with its link, execution mode and figure count."""
    rows = []
    for ch in chapters:
        mode = html.escape(ch.mode_text()) + (f"<br><small>{html.escape(ch.note)}</small>" if ch.note else "")
        if ch.error:
            mode += f'<br><small class="litebot-book-error">error: {html.escape(ch.error)}</small>'
        panels = f"{ch.panels_drawn} of {ch.panels}" if ch.panels else "–"
        rows.append(f'<tr><td><a href="{ch.page}">{html.escape(ch.title)}</a></td>'
                    f'<td class="litebot-book-mode" data-mode="{ch.mode}">{mode}</td>'
                    f'<td>{ch.figures}</td><td>{panels}</td></tr>')
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>litebot: the tutorial book</title>
<style>
body {{ font: 16px/1.55 system-ui, sans-serif; max-width: 60em; margin: 2em auto; padding: 0 1em; }}
table {{ border-collapse: collapse; width: 100%; }}
td, th {{ border-bottom: 1px solid #dde; padding: .4em .6em; text-align: left; vertical-align: top; }}
td.litebot-book-mode[data-mode="fast"] {{ color: #8a4b00; }}
.litebot-book-error {{ color: #b00020; }}
</style></head>
<body>
<h1>litebot: the tutorial book</h1>
<p>The tutorial notebooks of litebot, executed and rendered with their figures, so that they can be
read without running anything. {how}</p>
<p>The interactive panels are shown as they were first drawn; moving their controls needs a live
kernel: run <code>make lab</code> and open the notebook in JupyterLab. The exercises' solutions are
folded: click "Solution" to read one.</p>
<p><small>Built {html.escape(built)}.</small></p>
<table>
<thead><tr><th>Chapter</th><th>How it was executed</th><th>Figures</th><th>Panels drawn</th></tr></thead>
<tbody>
{chr(10).join(rows)}
</tbody></table>
</body></html>
"""


# --- the book ------------------------------------------------------------------------------------

def notebooks_in(sources: Sequence[Path]) -> List[Path]:
    """The ``*.ipynb`` files named, or inside the folders named, sorted by name."""
    found = []
    for src in map(Path, sources):
        found += sorted(src.glob("*.ipynb")) if src.is_dir() else [src]
    return sorted(found, key=lambda p: p.name)


def _records(out: Path) -> Dict[str, Chapter]:
    try:
        data = json.loads((out / "build.json").read_text())
        return {c["name"]: Chapter(**c) for c in data.get("chapters", [])}
    except (OSError, ValueError, TypeError):
        return {}


def build(sources: Sequence[Path], out: Path, execute_notebooks: bool = True,
          budget_s: float = BUDGET_S, executed_as: str = FAST, log=print) -> List[Chapter]:
    """Execute (or take as executed) the notebooks and write the book into ``out``.

    Parameters
    ----------
    sources : sequence of Path
        Notebooks, or folders of them.
    out : Path
        Gets ``index.html``, one ``<name>.html`` per notebook and ``build.json`` (the chapters'
        modes and runtimes, read again by the next build).
    execute_notebooks : bool
        False to convert the notebooks as they are (``--no-execute``).
    budget_s : float
        Seconds the full runs may take together (:data:`BUDGET_S`).
    executed_as : {"fast", "full"}
        With ``execute_notebooks=False``: the mode the given notebooks were executed in.

    Returns
    -------
    list of Chapter
        In the order of the contents page. Execution errors are on the pages and in
        ``Chapter.error``; the caller decides whether they fail the build.
    """
    import nbformat

    paths = notebooks_in(sources)
    if not paths:
        raise FileNotFoundError(f"no notebooks in {', '.join(map(str, sources))}")
    out.mkdir(parents=True, exist_ok=True)
    records = _records(out)
    for old in records.values():  # pages of the last build that this one may not write again
        if old.name not in {p.stem for p in paths}:
            (out / old.page).unlink(missing_ok=True)
    start, full_spent = time.monotonic(), 0.0
    # Titles first, for the pages' previous / next links; each page is written once executed.
    titles = [title_of(nbformat.read(path, as_version=4), path.stem) for path in paths]
    chapters = []
    for i, path in enumerate(paths):
        nb = nbformat.read(path, as_version=4)
        if execute_notebooks:
            ch = run_chapter(nb, path, budget_s - full_spent, records.get(path.stem),
                             budget_s=budget_s, log=log)
            full_spent += ch.full_spent_s
        else:
            given = executed_as if _executed(nb) else "none"
            ch = Chapter(name=path.stem, title=titles[i], mode=given, sha=_sha(nb),
                         error=_first_error(nb))
            if given != "none":
                ch.note = "executed before the book was built"
        ch.panels, ch.panels_drawn = draw_panels(nb)
        show_pictures(nb)
        ch.figures = count_figures(nb)
        chapters.append(ch)
        prev = Chapter(paths[i - 1].stem, titles[i - 1], FAST) if i else None
        nxt = Chapter(paths[i + 1].stem, titles[i + 1], FAST) if i + 1 < len(paths) else None
        (out / ch.page).write_text(chapter_html(nb, ch, path.parent, prev, nxt), encoding="utf-8")
        log(f"book: {path.name}: {ch.mode_text()}, {ch.figures} figures"
            + (f", ERROR {ch.error}" if ch.error else ""))
    total = time.monotonic() - start
    commit = _commit()
    built = (f"{_dt.datetime.now(_dt.timezone.utc):%Y-%m-%d %H:%M} UTC"
             + (f" from commit {commit}" if commit else "") + f", in {total:.0f} s")
    if execute_notebooks:
        full = sum(ch.mode == FULL for ch in chapters)
        how = (f"Each chapter was executed in full (<code>LITEBOT_FAST=0</code>) while the full runs "
               f"together fitted in {budget_s / 60:.0f} minutes ({full} of {len(chapters)} did); "
               f"the others ran short (<code>LITEBOT_FAST=1</code>, the version that "
               f"<code>make test</code> runs, with smaller loops and fewer trials).")
    else:
        how = "The notebooks were converted as they had been executed, without running them again."
    (out / "index.html").write_text(index_html(chapters, built, how), encoding="utf-8")
    (out / "build.json").write_text(json.dumps(
        {"built": built, "budget_s": budget_s, "seconds": round(total, 1),
         "chapters": [asdict(ch) for ch in chapters]}, indent=1))
    log(f"book: wrote {out / 'index.html'} ({len(chapters)} chapters, {total:.0f} s)")
    return chapters


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(prog="python scripts/book.py", description=__doc__.split("\n")[0])
    parser.add_argument("sources", nargs="*", type=Path, default=[REPO / "notebooks"],
                        help="notebooks or folders of them (default: the repository's notebooks/)")
    parser.add_argument("--out", type=Path, default=REPO / "out" / "book", help="default: out/book")
    parser.add_argument("--budget", type=float, default=BUDGET_S,
                        help=f"seconds the full runs may take together (default {BUDGET_S:.0f})")
    parser.add_argument("--no-execute", action="store_true",
                        help="convert the notebooks as they are, already executed")
    parser.add_argument("--executed-as", choices=[FULL, FAST], default=FAST,
                        help="with --no-execute: the mode they were executed in (default fast)")
    args = parser.parse_args(argv)
    chapters = build(args.sources, args.out, execute_notebooks=not args.no_execute,
                     budget_s=args.budget, executed_as=args.executed_as)
    failed = [f"{ch.name}: {ch.error}" for ch in chapters if ch.error]
    if failed:
        print("book: written, but these chapters raised while executing:\n  " + "\n  ".join(failed),
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
