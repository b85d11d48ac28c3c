# `make demo` runs the main job, `make test` the tests; each bootstraps .venv on first use.
VENV    := .venv
STAMP   := $(VENV)/.installed
PYPROJ  := pyproject.toml kit/pyproject.toml $(wildcard plugins/*/pyproject.toml) $(wildcard examples/*/pyproject.toml)
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

# the editable sources' bytecode, brought up to date before every run (pip compiles what it installs into the
# virtualenv, never an editable checkout; where PYTHONDONTWRITEBYTECODE is set, as on CI, every `demonet`
# process would otherwise compile its 70-odd modules again as it starts: 0.15 s of each `demonet learn`)
# (a file that does not compile is said so here and left to the tests to report: the step never fails)
BYTECODE = $(VENV)/bin/python -m compileall -q -j 0 core kit plugins examples || true

.PHONY: demo test test-all test-viewer bench setup clean

$(STAMP): $(PYPROJ) scripts/bootstrap.sh
	@scripts/bootstrap.sh

setup: $(STAMP)
	@$(BYTECODE)

demo: $(STAMP)
	@$(BYTECODE)
	$(VENV)/bin/demonet demo

# the suite (every capability, each at least once); test-all adds the slow tier: the same checks again on more
# conditions, looks, frame sizes and kills (tests marked slow)
# in two processes (pytest-xdist, a test file to a process)
test: $(STAMP)
	@$(BYTECODE)
	$(VENV)/bin/python -m pytest -q -n 2 --dist loadfile -m "not slow" --durations=15

test-all: $(STAMP)
	@$(BYTECODE)
	$(VENV)/bin/python -m pytest -q

# the real-viewer test (opt-in): Foxglove Studio's web app in headless Chromium; installs Chromium and its npm
# packages on first use (tests/viewer/setup.sh)
test-viewer: $(STAMP)
	@$(BYTECODE)
	DEMONET_VIEWER=1 $(VENV)/bin/python -m pytest -q -m viewer tests/test_viewer.py

bench: $(STAMP)
	$(VENV)/bin/python -m pip install -q -e ".[test,bench]"
	@$(BYTECODE)
	@for b in planner_scaling vision_fps vision_conditions learn_speed motion pipeline imitation_success load; do \
	  echo "== benchmarks/$$b.py"; $(VENV)/bin/python benchmarks/$$b.py || exit 1; done

clean:
	rm -rf $(VENV) demo-output
