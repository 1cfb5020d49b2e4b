"""The notebooks in a real browser, as a user opens them: JupyterLab driven by headless Chromium.

Run it with ``make test-browser`` (or ``LITEBOT_FAST=1 .venv/bin/python -m pytest -q -m browser``).
It is skipped, with the reason, when the ``playwright`` package or a Chromium binary is missing;
everything else that goes wrong fails it.

One JupyterLab server (from this environment, on a free 127.0.0.1 port, with a random token) serves
a temporary copy of the notebooks, each exercise's hidden solution inserted as a code cell where it
stands (:func:`litebot.tutorial.with_solutions`), so running cells never writes outputs into the
committed ones and every solution's ``assert`` runs;
``data/`` is linked beside the copy so that ``../data/...`` paths resolve. The kernels inherit
``LITEBOT_FAST=1`` and the default inline matplotlib backend. For each ``notebooks/*.ipynb`` the
test opens the notebook, runs "Run > Run All Cells" and checks that

- the notebook names a kernelspec (without one JupyterLab blocks on a kernel-choice dialog),
- every non-empty code cell ran, and no cell shows an error: neither an ``error`` output in the
  saved notebook nor a traceback rendered anywhere on the page (widget callbacks included),
- every widget the kernel displayed is rendered as an ipywidgets view, not as its text repr,
- in each output that holds sliders, moving each live slider with the keyboard (as a user would)
  changes what the panel draws (its images, canvases or text; the sliders' own readouts do not
  count), and raises no error. A slider that only sets a parameter for later (a jog step, say)
  opts out with ``slider.add_class("litebot-setting")``, and a disabled slider (``disabled`` on
  it, as a panel sets where the slider has no effect in its current state) is skipped: every
  other slider must redraw its panel.

``make test`` sets ``LITEBOT_NOTEBOOKS_IN_BROWSER=1``: the headless ``test_notebook_runs`` then
skips, this test is the notebooks' one execution, and it fails instead of skipping when Playwright
or Chromium is missing.

After the notebooks, :func:`test_book_in_browser` builds the book (``make book``'s
``scripts/book.py``) from the notebooks as this test left them executed (the solution cells taken
out again), without running them a second time, then opens its contents page and one chapter and checks that the figures are there.

A screenshot of each notebook, taken after the checks or at the failure, is kept as
``tests/artifacts/browser_<notebook>.png``, and one of the book's chapter as ``browser_book.png``.
Run the book's test alone with ``-k test_book_in_browser`` (``-k book`` matches "notebook" too):
with no notebook run in Lab, it executes the first one, short, through the builder.

Environment: ``LITEBOT_BROWSER_NOTEBOOKS`` points the test at another folder of notebooks (for
developing the test itself), ``LITEBOT_CHROMIUM`` at another browser binary, and
``LITEBOT_BROWSER_TIMEOUT`` bounds the run of one notebook's cells (seconds, default 300).
"""

import importlib.util
import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import nbformat
import pytest

from litebot.tutorial import with_solutions, without_solutions

try:
    from playwright.sync_api import sync_playwright
except ImportError:  # the skip below says so
    sync_playwright = None

pytestmark = pytest.mark.browser

REPO = Path(__file__).resolve().parents[1]
NOTEBOOKS = Path(os.environ.get("LITEBOT_BROWSER_NOTEBOOKS") or REPO / "notebooks")
ARTIFACTS = REPO / "tests" / "artifacts"
# Set by ``make test``: the headless test_notebook_runs left the execution to this test, which
# must then run rather than skip.
IN_BROWSER = os.environ.get("LITEBOT_NOTEBOOKS_IN_BROWSER") == "1"
RUN_TIMEOUT = float(os.environ.get("LITEBOT_BROWSER_TIMEOUT", "300"))
STEP_TIMEOUT_MS = 30_000  # any single click, load or selector wait
KERNEL_TIMEOUT = 90.0  # seconds from opening a notebook to its kernel being connected and idle
SLIDER_TIMEOUT = 60.0  # seconds at most for a panel to redraw after a slider moved
SLIDER_QUIET = 3.0  # seconds of an idle kernel after which a panel that did not redraw never will
SETTING_CLASS = "litebot-setting"  # a slider with this class sets a value and need not redraw
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
LAB_SETTINGS = {
    # The news prompt is a toast over the notebook; it would also ask the network.
    "@jupyterlab/apputils-extension/notification": {"fetchNews": "false"},
    # Windowing detaches off-screen cells from the DOM, where the checks could not see them.
    "@jupyterlab/notebook-extension/tracker": {"windowingMode": "none"},
}
# IPython tracebacks carry the first line; a SyntaxError shows only "SyntaxError: ...".
TRACEBACK = re.compile(r"Traceback \(most recent call last\)|^\s*\w*(Error|Exception)\b:?", re.M)


def _notebooks():
    return sorted(NOTEBOOKS.glob("*.ipynb"))


def _chromium():
    for name in (os.environ.get("LITEBOT_CHROMIUM"), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def _free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _stage(root):
    """Copy the notebooks into ``root/notebooks``, each exercise's solution inserted as a code cell
    after it (:func:`litebot.tutorial.with_solutions`), beside a ``root/data`` link to the repo's
    data."""
    shutil.copytree(NOTEBOOKS, root / "notebooks", ignore=shutil.ignore_patterns(".ipynb_checkpoints"))
    for path in _notebooks():
        nbformat.write(with_solutions(nbformat.read(path, as_version=4)), root / "notebooks" / path.name)
    if (REPO / "data").exists():
        (root / "data").symlink_to(REPO / "data", target_is_directory=True)
    for name, values in LAB_SETTINGS.items():
        path = root / "settings" / f"{name}.jupyterlab-settings"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(values))


def _lab_env(root):
    env = dict(os.environ, LITEBOT_FAST="1", PYTHONDONTWRITEBYTECODE="1")
    # The suite's Agg backend (conftest) would hide every figure; a user gets the inline one.
    env.pop("MPLBACKEND", None)
    for var, sub in [("JUPYTERLAB_SETTINGS_DIR", "settings"), ("JUPYTERLAB_WORKSPACES_DIR", "workspaces"),
                     ("JUPYTER_CONFIG_DIR", "config"), ("JUPYTER_RUNTIME_DIR", "runtime"),
                     ("IPYTHONDIR", "ipython")]:
        env[var] = str(root / sub)
    return env


def _wait_ready(proc, url, log, timeout=90.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"JupyterLab exited with {proc.returncode}:\n{_tail(log)}")
        try:
            with urllib.request.urlopen(url, timeout=2) as reply:
                if reply.status == 200:
                    return
        except (urllib.error.URLError, OSError):
            pass
        time.sleep(0.5)
    raise RuntimeError(f"JupyterLab did not answer {url.split('?')[0]} within {timeout:.0f} s:\n{_tail(log)}")


def _tail(log, n=40):
    return "\n".join(Path(log).read_text(errors="replace").splitlines()[-n:])


def _die_with_parent():
    """In the server's child process: have Linux send it SIGTERM if pytest dies without cleaning up."""
    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _stop(proc, base, token):
    """Shut the server down through its API (it stops its kernels), then by signal if need be."""
    if proc.poll() is None:
        try:
            request = urllib.request.Request(f"{base}/api/shutdown", method="POST",
                                             headers={"Authorization": f"token {token}"})
            urllib.request.urlopen(request, timeout=5).close()
            proc.wait(timeout=15)
        except (urllib.error.URLError, OSError, subprocess.TimeoutExpired):
            pass
    for sig in (signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            return
        try:
            os.killpg(proc.pid, sig)
            proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            pass


def _shut_kernels(base, token):
    """Stop every kernel the server runs: a finished notebook's kernel would otherwise stay up
    (with its worlds and threads) through the notebooks after it, which share the two cores."""
    headers = {"Authorization": f"token {token}"}
    try:
        with urllib.request.urlopen(urllib.request.Request(f"{base}/api/kernels", headers=headers),
                                    timeout=10) as response:
            kernels = json.loads(response.read())
        for kernel in kernels:
            request = urllib.request.Request(f"{base}/api/kernels/{kernel['id']}", method="DELETE",
                                             headers=headers)
            urllib.request.urlopen(request, timeout=30).close()
    except (urllib.error.URLError, OSError):
        pass  # the next notebook's own checks still run; at worst the kernel stays up


@pytest.fixture(scope="module")
def lab():
    """A JupyterLab server on a temporary copy of the notebooks: (base url, token, notebook folder)."""
    with tempfile.TemporaryDirectory(prefix="litebot-lab-") as tmp:
        root = Path(tmp)
        _stage(root)
        port, token = _free_port(), secrets.token_hex(16)
        base = f"http://127.0.0.1:{port}"
        log = root / "jupyterlab.log"
        command = [sys.executable, "-m", "jupyterlab", "--no-browser", "--ServerApp.ip=127.0.0.1",
                   f"--ServerApp.port={port}", "--ServerApp.port_retries=0",
                   f"--IdentityProvider.token={token}", f"--ServerApp.root_dir={root / 'notebooks'}",
                   "--LabApp.news_url=None",
                   "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]
        if os.geteuid() == 0:
            command.append("--allow-root")
        with open(log, "wb") as out:
            proc = subprocess.Popen(command, cwd=root / "notebooks", env=_lab_env(root),
                                    stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                    start_new_session=True,
                                    preexec_fn=_die_with_parent if sys.platform == "linux" else None)
        try:
            _wait_ready(proc, f"{base}/api/status?token={token}", log)
            yield base, token, root / "notebooks"
        finally:
            _stop(proc, base, token)


def _skip(why):
    """Skip, unless the headless notebook runs were handed to this test: then fail, since no
    other test executes the notebooks."""
    if IN_BROWSER:
        pytest.fail(f"{why}, and LITEBOT_NOTEBOOKS_IN_BROWSER=1 left the notebooks' execution to "
                    "this test; run `make setup`, or run the notebooks headless with "
                    "`LITEBOT_FAST=1 .venv/bin/python -m pytest tests/test_notebooks.py`")
    pytest.skip(why)


@pytest.fixture(scope="module")
def browser():
    if sync_playwright is None:
        _skip("the playwright package is not installed (pip install playwright)")
    executable = _chromium()
    if executable is None:
        _skip("no Chromium binary found (apt-get install chromium, or set LITEBOT_CHROMIUM)")
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS,
                                              timeout=STEP_TIMEOUT_MS)
        try:
            yield chromium
        finally:
            chromium.close()


# --- what the page shows -------------------------------------------------------------------------

_STATE_JS = """() => {
  const cells = [...document.querySelectorAll('.jp-Notebook .jp-CodeCell')];
  const prompt = c => (c.querySelector('.jp-InputPrompt') || {}).textContent || '';
  const source = c => ((c.querySelector('.cm-content') || {}).textContent || '').trim();
  const indicator = document.querySelector('.jp-Notebook-ExecutionIndicator');
  const bar = (document.getElementById('jp-main-statusbar') || {}).innerText || '';
  const kernel = (document.querySelector('.jp-NotebookPanel-toolbar .jp-KernelName') || {}).innerText || '';
  return {
    kernel: kernel.trim(),
    connection: (bar.match(/\\|\\s*(\\w+)/) || [null, null])[1],
    running: cells.filter(c => prompt(c).includes('*')).length,
    unrun: cells.filter(c => source(c) && !/\\[\\d+\\]/.test(prompt(c))).length,
    status: indicator ? indicator.dataset.status : null,
    dialog: [...document.querySelectorAll('.jp-Dialog')].map(d => d.innerText).join('\\n'),
    stderr: [...document.querySelectorAll(
      '.jp-OutputArea-output[data-mime-type="application/vnd.jupyter.stderr"]')].map(e => e.innerText),
  };
}"""

# A digest of what the outputs draw: images, canvases and text, with the sliders (whose readouts
# change by themselves when moved) and the prompts left out.
_DRAWING_JS = """() => {
  const skip = '.widget-slider, .widget-readout, .jp-OutputPrompt';
  const parts = [];
  for (const area of document.querySelectorAll('.jp-Notebook .jp-Cell-outputArea')) {
    for (const img of area.querySelectorAll('img')) if (!img.closest(skip)) parts.push(img.src);
    for (const cv of area.querySelectorAll('canvas')) if (!cv.closest(skip)) {
      try { parts.push(cv.toDataURL()); } catch (e) { parts.push('tainted canvas'); }
    }
    for (const svg of area.querySelectorAll('svg')) if (!svg.closest(skip)) parts.push(svg.outerHTML);
    const copy = area.cloneNode(true);
    copy.querySelectorAll(skip).forEach(e => e.remove());
    parts.push(copy.textContent);
  }
  const text = parts.join('\\u0000');
  let h = 5381;
  for (let i = 0; i < text.length; i++) h = (h * 33 + text.charCodeAt(i)) | 0;
  return text.length + ':' + h;
}"""


def _state(page):
    return page.evaluate(_STATE_JS)


def _tracebacks(state):
    return [text for text in state["stderr"] if TRACEBACK.search(text)]


def _fail_on_dialog(state, when):
    if state["dialog"].strip():
        pytest.fail(f"a JupyterLab dialog blocks the notebook {when}: {state['dialog'].strip()[:500]}")


def _open(page, base, token, name):
    page.goto(f"{base}/lab/tree/{name}?reset&token={token}", wait_until="domcontentloaded")
    page.wait_for_selector(".jp-NotebookPanel .jp-Notebook .jp-Cell")
    # The execution indicator reads "idle" before any kernel exists, and Run All before the kernel
    # is connected opens a kernel-choice dialog: wait for the status bar to report it idle.
    deadline = time.monotonic() + KERNEL_TIMEOUT
    while True:
        state = _state(page)
        _fail_on_dialog(state, "on opening")
        if state["connection"] == "Idle" and state["kernel"] not in ("", "No Kernel"):
            return
        if time.monotonic() > deadline:
            pytest.fail(f"the kernel was not ready {KERNEL_TIMEOUT:.0f} s after opening the notebook "
                        f"(kernel {state['kernel']!r}, status {state['connection']!r})")
        time.sleep(0.3)


def _run_all(page):
    page.locator(".lm-MenuBar-itemLabel").get_by_text("Run", exact=True).click()
    page.locator(".lm-Menu-itemLabel").get_by_text("Run All Cells", exact=True).click()
    deadline = time.monotonic() + RUN_TIMEOUT
    time.sleep(0.5)  # Lab marks the queued cells [*] at once; let it
    while True:
        state = _state(page)
        _fail_on_dialog(state, "while its cells run")
        settled = state["running"] == 0 and state["status"] == "idle" and state["connection"] == "Idle"
        # Run All stops at the first error, leaving the cells after it unrun.
        if settled and (state["unrun"] == 0 or _tracebacks(state)):
            return state
        if time.monotonic() > deadline:
            pytest.fail(f"the cells did not finish within {RUN_TIMEOUT:.0f} s "
                        f"({state['running']} running, {state['unrun']} not run, "
                        f"kernel {state['connection']})")
        time.sleep(0.5)


def _save(page, path):
    """Save the notebook through Lab and return the saved model, as the kernel's outputs left it."""
    before = path.stat().st_mtime_ns
    page.locator(".jp-NotebookPanel-toolbar [data-command='docmanager:save']").click()
    deadline = time.monotonic() + STEP_TIMEOUT_MS / 1000
    while time.monotonic() < deadline:
        time.sleep(0.3)
        # The server rewrites the file in place: a changed mtime may still be a half-written file.
        # Lab clears the dirty mark once the server has answered, that is once the file is whole.
        dirty = page.locator(".lm-TabBar-tab.jp-mod-current.jp-mod-dirty").count()
        if path.stat().st_mtime_ns != before and not dirty:
            try:
                return nbformat.read(path, as_version=4)
            except ValueError:  # not JSON yet
                continue
    pytest.fail(f"JupyterLab did not save {path.name} within {STEP_TIMEOUT_MS / 1000:.0f} s of being asked")


def _saved_errors(nb):
    return [f"cell {i}: {out.get('ename')}: {out.get('evalue')}"
            for i, cell in enumerate(nb.cells) if cell.cell_type == "code"
            for out in cell.get("outputs", []) if out.get("output_type") == "error"]


def _widget_outputs(nb):
    return sum("application/vnd.jupyter.widget-view+json" in out.get("data", {})
               for cell in nb.cells if cell.cell_type == "code" for out in cell.get("outputs", []))


def _rendered_widgets(page):
    """How many of the cells' own outputs hold an ipywidgets view."""
    return page.evaluate("""() => [...document.querySelectorAll(
        '.jp-Notebook .jp-Cell-outputArea > .jp-OutputArea-child > .jp-OutputArea-output')]
        .filter(o => o.matches('.jupyter-widgets') || o.querySelector('.jupyter-widgets')).length""")


def _busy(page):
    state = _state(page)
    return state["connection"] != "Idle" or state["status"] != "idle"


def _wait_redraw(page, before):
    """Wait until the drawing differs from ``before``; False once the kernel has been idle for
    ``SLIDER_QUIET`` s without it changing (a slow redraw keeps the kernel busy, so it is waited for)."""
    deadline = time.monotonic() + SLIDER_TIMEOUT
    quiet_since = time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(0.2)
        if page.evaluate(_DRAWING_JS) != before:
            return True
        if _busy(page):
            quiet_since = time.monotonic()
        elif time.monotonic() - quiet_since > SLIDER_QUIET:
            return False
    return False


def _wait_quiet(page, quiet=1.0):
    """Let the redraws that the key presses queued finish, so the next check starts from rest."""
    deadline = time.monotonic() + SLIDER_TIMEOUT
    quiet_since = time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - quiet_since < quiet:
        time.sleep(0.2)
        if _busy(page):
            quiet_since = time.monotonic()


def _value(handle):
    # noUiSlider rounds aria-valuenow to one decimal (0.01 and 0.025 both read "0.0"); the
    # valuetext carries the slider's own readout format
    return handle.get_attribute("aria-valuenow"), handle.get_attribute("aria-valuetext")


def _nudge(page, handle):
    """Move a slider by keyboard as a user would; return whether its value moved."""
    start = _value(handle)
    handle.focus()
    for key in ("ArrowRight", "ArrowLeft"):  # Left when it already sits at its maximum
        for _ in range(3):
            page.keyboard.press(key)
        if _value(handle) != start:
            return True
    return False


# ipywidgets sets ``disabled`` on a disabled slider's noUiSlider target (``.noUi-target``).
_DISABLED_JS = "h => !!h.closest('.noUi-target[disabled], .widget-slider[disabled]')"


def _check_sliders(page):
    """In every output that holds sliders, each enabled one must change what the notebook draws;
    a disabled slider (one with no effect in the panel's current state) is skipped."""
    areas = page.locator(".jp-Notebook .jp-Cell-outputArea").filter(has=page.locator(".widget-slider"))
    for a in range(areas.count()):
        # Disabled sliders stay in the list and are skipped when their turn comes: a redraw may
        # disable or enable one, and a filtered list would shift under the indices.
        handles = areas.nth(a).locator(f".widget-slider:not(.{SETTING_CLASS}) .noUi-handle")
        cell = areas.nth(a).evaluate(
            "e => [...document.querySelectorAll('.jp-Notebook .jp-Cell')].indexOf(e.closest('.jp-Cell'))")
        failed = []
        for h in range(handles.count()):
            handle = handles.nth(h)
            if handle.evaluate(_DISABLED_JS):
                continue  # no effect in the panel's current state
            handle.scroll_into_view_if_needed()
            label = handle.locator("xpath=ancestor::*[contains(@class,'widget-slider')][1]//label")
            name = (label.first.inner_text() if label.count() else "") or f"#{h}"
            before = page.evaluate(_DRAWING_JS)
            if not _nudge(page, handle):
                failed.append(f"{name!r} did not move")
            elif _wait_redraw(page, before):
                _wait_quiet(page)
            else:
                failed.append(f"{name!r} moved but the drawing stayed the same")
        if failed:
            pytest.fail(f"moving the sliders in the output of cell {cell} changed nothing: "
                        + "; ".join(failed) + " (a slider that sets a parameter without redrawing "
                        f"can say so: slider.add_class({SETTING_CLASS!r}); one with no effect in "
                        "the panel's state is disabled)")
        state = _state(page)
        if _tracebacks(state):
            pytest.fail("moving a slider raised an error:\n" + _tracebacks(state)[0][-2000:])


def _screenshot(page, name):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    height = page.evaluate("""() => {
        const s = document.querySelector('.jp-NotebookPanel .jp-WindowedPanel-outer');
        if (!s) return 0;
        s.scrollTop = 0;
        return s.scrollHeight; }""")
    # A viewport as tall as the notebook shows it whole; Chromium caps the size of a capture.
    page.set_viewport_size({"width": 1280, "height": max(900, min(int(height) + 200, 16000))})
    time.sleep(0.5)
    page.screenshot(path=str(ARTIFACTS / f"browser_{Path(name).stem}.png"))


# --- the test ------------------------------------------------------------------------------------

@pytest.mark.parametrize("notebook", _notebooks(), ids=lambda p: p.stem)
def test_notebook_in_browser(notebook, browser, lab):
    kernelspec = nbformat.read(notebook, as_version=4).metadata.get("kernelspec", {})
    if not kernelspec.get("name"):
        pytest.fail(f"{notebook.name} has no kernelspec in its metadata, so JupyterLab would ask for a "
                    "kernel; save it from JupyterLab with the Python 3 kernel (metadata.kernelspec.name)")
    base, token, served = lab
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    context.set_default_timeout(STEP_TIMEOUT_MS)
    page = context.new_page()
    try:
        _open(page, base, token, notebook.name)
        state = _run_all(page)
        saved = _save(page, served / notebook.name)
        errors = _saved_errors(saved)
        shown = _tracebacks(state)
        assert not errors and not shown, (
            f"{notebook.name} shows an error after Run All: {errors}\n" + "\n".join(t[-2000:] for t in shown))
        assert state["unrun"] == 0, f"{state['unrun']} code cells of {notebook.name} did not run"
        expected, rendered = _widget_outputs(saved), _rendered_widgets(page)
        assert rendered >= expected, (
            f"the kernel displayed {expected} widgets but the page renders {rendered}: "
            "is the ipywidgets JupyterLab extension (jupyterlab_widgets) installed?")
        _check_sliders(page)
    finally:
        try:
            _screenshot(page, notebook.name)
        finally:
            context.close()
            _shut_kernels(base, token)


# --- the book ------------------------------------------------------------------------------------

BOOK_PY = REPO / "scripts" / "book.py"

# Every image of the page: how many there are, carry image data, and decoded to a picture.
_FIGURES_JS = """() => {
  const imgs = [...document.querySelectorAll('img')];
  return {all: imgs.length,
          data: imgs.filter(i => i.src.startsWith('data:image/') && i.src.length > 100).length,
          decoded: imgs.filter(i => i.complete && i.naturalWidth > 0).length};
}"""

# Each <details> block: open or not, and whether any of its content (the solution) is visible.
# A closed block's content keeps its layout boxes in Chromium; checkVisibility() sees it hidden.
_DETAILS_JS = """() => [...document.querySelectorAll('details')].map(d => ({
  open: d.open, shown: [...d.children].filter(e => e.tagName !== 'SUMMARY')
                                      .some(e => e.checkVisibility())}))"""


def _book_module():
    spec = importlib.util.spec_from_file_location("litebot_book", BOOK_PY)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # its dataclass looks itself up there
    spec.loader.exec_module(module)
    return sys.modules[spec.name]


def _was_run(path):
    return any(c.cell_type == "code" and c.get("execution_count")
               for c in nbformat.read(path, as_version=4).cells)


def test_book_in_browser(browser, lab, tmp_path):
    """The book built from the notebooks that Lab ran above (not a third execution): its contents
    page links every chapter and says how each ran, and a chapter shows its figures, decoded."""
    book = _book_module()
    served = lab[2]
    notebooks = sorted(served.glob("*.ipynb"))
    out = tmp_path / "book"
    if any(map(_was_run, notebooks)):
        # the book's chapters as a reader gets them: the solutions folded, not run as cells
        executed = tmp_path / "executed"
        executed.mkdir()
        for path in notebooks:
            nbformat.write(without_solutions(nbformat.read(path, as_version=4)), executed / path.name)
        chapters = book.build([executed], out, execute_notebooks=False, executed_as=book.FAST)
    else:  # this test alone (-k): nothing ran in Lab, so the builder executes one chapter, short
        notebooks = notebooks[:1]
        chapters = book.build(notebooks, out, budget_s=0)
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    context.set_default_timeout(STEP_TIMEOUT_MS)
    # The pages name MathJax and require.js on a CDN; the figures must not need the network.
    context.route(re.compile(r"^https?://"), lambda route: route.abort())
    page = context.new_page()
    chapter = next((c for c in chapters if c.figures), None)
    try:
        page.goto((out / "index.html").as_uri(), wait_until="load")
        links = page.eval_on_selector_all("table a", "as => as.map(a => a.getAttribute('href'))")
        assert links == [f"{p.stem}.html" for p in notebooks], "the contents page links every chapter"
        modes = page.eval_on_selector_all("td.litebot-book-mode", "tds => tds.map(t => t.dataset.mode)")
        assert modes == [c.mode for c in chapters] and set(modes) <= {"full", "fast", "none"}
        assert chapter is not None, f"no chapter of the book has a figure: {[c.mode_text() for c in chapters]}"
        page.locator(f"table a[href='{chapter.page}']").click()
        page.wait_for_load_state("load")
        assert page.url.endswith(chapter.page)
        figures = page.evaluate(_FIGURES_JS)
        assert figures["all"] > 0 and figures["data"] == figures["all"] == figures["decoded"], (
            f"{chapter.page}: {figures} (images: all, with data, decoded)")
        assert figures["data"] >= chapter.figures
        assert page.locator(".litebot-book-mode").first.get_attribute("data-mode") == chapter.mode
        folded = page.evaluate(_DETAILS_JS)
        assert not any(d["open"] or d["shown"] for d in folded), f"a solution shows unfolded: {folded}"
    finally:
        try:
            ARTIFACTS.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(ARTIFACTS / "browser_book.png"))
        finally:
            context.close()


if __name__ == "__main__":  # scripts/test.sh asks whether this test can run here: exit 0 if so
    sys.exit(0 if sync_playwright is not None and _chromium() else 1)
