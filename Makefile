# litebot: `make demo` runs the main job, `make test` the whole suite; both set themselves up first.
VENV ?= .venv
PY := $(VENV)/bin/python
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: setup demo test test-browser lab bench clean

setup:
	@VENV=$(VENV) bash scripts/setup.sh

demo: setup
	$(PY) -m litebot.cli run --out out

test: setup
	LITEBOT_FAST=1 $(PY) -m pytest -q -m "not browser"
	$(MAKE) --no-print-directory test-browser

test-browser: setup
	LITEBOT_FAST=1 $(PY) -m pytest -q -m browser

lab: setup
	$(VENV)/bin/jupyter lab notebooks/

bench: setup
	$(PY) benchmarks/render.py
	$(PY) benchmarks/ik.py

clean:
	rm -rf out .pytest_cache
