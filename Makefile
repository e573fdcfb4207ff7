# ringlake: every target sets itself up on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PROFILE ?= demo
LAKE ?= data/lake
WORKERS ?=

.PHONY: setup collect test lint bench catalog check clean chromium report replay

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# The CPU build of torch first: a wider range would pull a CUDA build of several GB.
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[dev,ray,agents]'
	touch $(STAMP)

collect: $(STAMP)
	$(PY) -m ringlake collect --profile $(PROFILE) --lake $(LAKE) $(if $(WORKERS),--workers $(WORKERS))

test: $(STAMP) chromium
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check bench collect lake queries ringlake viz tests examples
	$(VENV)/bin/ruff format --check bench collect lake queries ringlake viz tests examples

bench: $(STAMP)
	$(PY) -m bench.collector
	$(PY) -m bench.training
	$(PY) -m bench.ray
	$(PY) -m bench.lake
	$(PY) -m ringlake collect --profile bench --lake data/bench-lake
	$(PY) -m bench.metrics --lake data/bench-lake --record
	$(PY) -m bench.catalog --lake data/bench-lake --record

catalog: $(STAMP)
	$(PY) -m ringlake catalog --lake $(LAKE)

check: $(STAMP)
	$(PY) -m lake check --lake $(LAKE)

clean:
	rm -rf $(VENV) data reports

# Headless Chromium for the report's browser test: Debian's package, installed once.
chromium:
	command -v chromium >/dev/null || (apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium)

# `make report [LAKE=...] [RUN=...]`: reports/<run>/index.html (offline) and its figures as PNG.
RUN ?=
REPORTS ?= reports
report: $(STAMP)
	$(PY) -m viz report --lake $(LAKE) $(if $(RUN),--run $(RUN)) --out $(REPORTS) --png

# `make replay [LAKE=...] [RUN=...] [PHASE=eval] [SCENARIO=...] [EPISODE=0]`: one episode as
# reports/replays/<run>/<phase>-<scenario>-episode-<n>.rrd, to open with `.venv/bin/rerun FILE`.
PHASE ?= eval
SCENARIO ?=
EPISODE ?= 0
replay: $(STAMP)
	$(PY) -m viz replay --lake $(LAKE) $(if $(RUN),--run $(RUN)) --phase $(PHASE) \
		$(if $(SCENARIO),--scenario $(SCENARIO)) --episode $(EPISODE)
