# acbins: every set-up step lives here, so a fresh machine needs only `make demo` or `make test`.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.acbins-installed
# torch 2.13.0 is the CPU build on this machine's disk; pinning it here keeps pip from
# resolving a multi-GB CUDA build (pyproject only asks for a range it satisfies).
TORCH ?= torch==2.13.0
PYOPENGL := 3.1.7
# Debian packages: Mesa's EGL (software rendering, no display) and OSMesa for pyrender;
# chromium for the viewer's browser tests (Playwright drives it; it cannot download its own).
APT_PACKAGES := libegl1 libgl1 libgl1-mesa-dri libgles2 libosmesa6 chromium
DEMO_OUT ?= demo-out
PYTEST_FLAGS ?=

export OPENBLAS_NUM_THREADS ?= 1
export LP_NUM_THREADS ?= 1

.PHONY: setup system-deps demo test test-slow test-all bench lint schemas clean

setup: $(STAMP)

system-deps:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing system packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else echo "warning: missing system packages:$$missing (need root and apt-get); GL backends may be unavailable"; fi; \
	fi

$(STAMP): pyproject.toml Makefile
	@$(MAKE) --no-print-directory system-deps
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip setuptools wheel
	$(PIP) install -q $(TORCH)
	$(PIP) install -q -e '.[dev]'
	@# pyrender 0.1.45 pins PyOpenGL 3.1.0, whose OSMesa binding is broken; 3.1.7 fixes it and
	@# keeps EGL working. Asking for both in one resolve makes pip backtrack to pyrender 0.1.18,
	@# so the upgrade is its own step (check_install then verifies both versions).
	$(PIP) install -q 'PyOpenGL==$(PYOPENGL)' 2>&1 | grep -v "pyrender 0.1.45 requires" || true
	$(PY) -m acbins.cli.check_install
	@touch $(STAMP)

demo: setup
	bash scripts/demo.sh $(DEMO_OUT)

# The default suite: fast tests (GL tests skip with a reason where no GL platform exists).
# pytest exits 5 when it collected nothing: that is a failure here, never a silent pass.
test: setup
	$(VENV)/bin/pytest -m "not slow and not cluster" $(PYTEST_FLAGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "error: pytest collected no tests"; exit 1; fi; exit $$rc

test-slow: setup
	$(VENV)/bin/pytest -m "slow or cluster" $(PYTEST_FLAGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "error: pytest collected no slow tests"; exit 1; fi; exit $$rc

test-all: test test-slow

bench: setup
	$(PY) benchmarks/run.py --out BENCHMARKS.md

lint: setup
	$(VENV)/bin/ruff check .

schemas: setup
	$(PY) -c "from acbins.store.schema import write_json_schemas; write_json_schemas('schemas')"

clean:
	rm -rf $(DEMO_OUT) bench-out .pytest_cache .ruff_cache
