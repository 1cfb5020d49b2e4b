#!/usr/bin/env bash
# `make test`: the whole suite, every notebook executed once.
#
# Where Playwright and a Chromium are there, the notebooks run in JupyterLab (tests/test_browser.py,
# solutions included) and their headless runs in tests/test_notebooks.py skip
# (LITEBOT_NOTEBOOKS_IN_BROWSER=1). The browser test then runs beside the rest of the suite, not
# after it: much of its time is the browser's and the kernels' waits, and the machine has two cores.
# The rest of the suite's output is kept in out/test-suite.log and printed when both are done.
# Without a browser the notebooks run headless and the browser test skips, one run after the other.
set -uo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
export LITEBOT_FAST=1

in_browser=0
"$PY" tests/test_browser.py 2>/dev/null && in_browser=1  # Playwright and a Chromium are there
export LITEBOT_NOTEBOOKS_IN_BROWSER=$in_browser

if [ "$in_browser" = 1 ]; then
  mkdir -p out
  echo "test: the suite (log: out/test-suite.log) beside the browser test, which executes the notebooks"
  "$PY" -m pytest -q -m "not browser" > out/test-suite.log 2>&1 &
  suite=$!
  "$PY" -m pytest -q -m browser
  browser_rc=$?
  wait "$suite"
  suite_rc=$?
  echo "--- the suite without the browser test (out/test-suite.log):"
  cat out/test-suite.log
else
  echo "test: no Playwright or Chromium: the notebooks run headless, the browser test skips"
  "$PY" -m pytest -q -m "not browser"
  suite_rc=$?
  "$PY" -m pytest -q -m browser
  browser_rc=$?
fi
echo "test: suite exit $suite_rc, browser test exit $browser_rc"
[ "$suite_rc" = 0 ] && [ "$browser_rc" = 0 ]
