# Two commands do everything on a fresh machine:  make bench-quick  and  make test.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
# torch is pinned first so that pip takes the CPU wheel this machine keeps on disk;
# elsewhere the same line installs PyPI's default build for the platform.
TORCH ?= torch==2.13.0

.PHONY: setup bench-quick test render clean

$(BIN)/volgi: pyproject.toml
	@# VTK's offscreen peer needs Mesa's OSMesa (Debian: libosmesa6); best effort, tests skip without it
	-@dpkg -s libosmesa6 >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	   (apt-get install -y -qq libosmesa6 >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq libosmesa6 >/dev/null 2>&1)); } || true
	@# the browser tests of `volgi explore` and report.html drive Debian's chromium; best effort, they skip without it
	-@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	   (apt-get install -y -qq chromium >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq chromium >/dev/null 2>&1)); } || true
	@# `.vdb` volumes are read by OpenVDB's own Python bindings (Debian: python3-openvdb), in the
	@# system Python they are built for (volgi/vdb.py); best effort, the tests skip without them
	-@/usr/bin/python3 -c "import pyopenvdb" >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	   (apt-get install -y -qq python3-openvdb >/dev/null 2>&1 || (apt-get update -qq && apt-get install -y -qq python3-openvdb >/dev/null 2>&1)); } || true
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q "$(TORCH)"
	$(BIN)/python -m pip install -q -e ".[dev]"
	touch $(BIN)/volgi

setup: $(BIN)/volgi

bench-quick: setup
	$(BIN)/volgi bench --quick --out out/bench

render: setup
	$(BIN)/volgi render-all -o out/render

test: setup
	$(BIN)/python -m pytest -n 2 tests

clean:
	rm -rf out .pytest_cache
