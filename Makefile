# `make demo` runs the main job, `make test` the tests; each bootstraps .venv on first use.
VENV    := .venv
STAMP   := $(VENV)/.installed
PYPROJ  := pyproject.toml $(wildcard plugins/*/pyproject.toml) $(wildcard examples/*/pyproject.toml)
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: demo test bench setup clean

$(STAMP): $(PYPROJ) scripts/bootstrap.sh
	@scripts/bootstrap.sh

setup: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/demonet demo

test: $(STAMP)
	$(VENV)/bin/python -m pytest -q

bench: $(STAMP)
	$(VENV)/bin/python -m pip install -q -e ".[test,bench]"
	@for b in planner_scaling vision_fps vision_conditions learn_speed motion pipeline imitation_success load; do \
	  echo "== benchmarks/$$b.py"; $(VENV)/bin/python benchmarks/$$b.py || exit 1; done

clean:
	rm -rf $(VENV) demo-output
