# litebot: `make demo` runs the main job, `make test` the whole suite, `make book` renders the notebooks
# into out/book/; each sets itself up first.
VENV ?= .venv
PY := $(VENV)/bin/python
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: setup demo test test-browser lab book bench clean

setup:
	@VENV=$(VENV) bash scripts/setup.sh

demo: setup
	$(PY) -m litebot.cli run --out out

# scripts/test.sh: every notebook executed once, in JupyterLab where a browser is there (beside the
# rest of the suite), else headless.
test: setup
	PY=$(PY) bash scripts/test.sh

test-browser: setup
	LITEBOT_FAST=1 $(PY) -m pytest -q -m browser

lab: setup
	$(VENV)/bin/jupyter lab notebooks/

# Every notebook executed (in full while the full runs fit in 10 minutes, else LITEBOT_FAST=1) and
# written as a static HTML site: out/book/index.html.
book: setup
	$(PY) scripts/book.py --out out/book notebooks

bench: setup
	$(PY) benchmarks/render.py
	$(PY) benchmarks/ik.py

clean:
	rm -rf out .pytest_cache
