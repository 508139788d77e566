# Targets assume the Debian packages from bootstrap.sh; run `sh bootstrap.sh TARGET`
# on a fresh machine. Every target is idempotent and quick when nothing changed.
SYSTEM_PYTHON ?= /usr/bin/python3
VENV ?= .venv
PY := $(VENV)/bin/python
OUT ?= out/demo
SCENE ?= houdini_style_scenes/dam_break.toml
PRESET ?= preview
PYTEST_ARGS ?=
# The real-Blender test tier (tests/test_blender.py): Blender as a Python module in its own
# environment, since bpy pins a numpy of its own. When bpy cannot be installed for this Python,
# $(BLENDER_VENV)/UNAVAILABLE says why and the tier reports that reason instead of running.
BLENDER_VENV ?= .venv-blender
BPY_VERSION ?= 5.0.1

.PHONY: venv blender-venv demo test test-fast bench clean

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(SYSTEM_PYTHON) -m venv --system-site-packages $(VENV)
	# numpy stays at the version Debian's pyopenvdb was built against.
	$(SYSTEM_PYTHON) -c 'import numpy; print("numpy==" + numpy.__version__)' > $(VENV)/constraints.txt
	$(PY) -m pip install -q --disable-pip-version-check -c $(VENV)/constraints.txt -e '.[test]'
	# numba's kernels compiled once now, into __pycache__, not at every command's first use
	$(VENV)/bin/foamfx compile || echo "warning: 'foamfx compile' failed; the first runs compile the kernels"
	touch $@

venv: $(VENV)/.installed

$(BLENDER_VENV)/.installed: Makefile
	rm -f $(BLENDER_VENV)/UNAVAILABLE
	test -x $(BLENDER_VENV)/bin/python || $(SYSTEM_PYTHON) -m venv $(BLENDER_VENV)
	if $(BLENDER_VENV)/bin/python -m pip install -q --disable-pip-version-check bpy==$(BPY_VERSION) \
	    > $(BLENDER_VENV)/pip.log 2>&1; then touch $@; else \
	    echo "bpy $(BPY_VERSION) could not be installed for $$($(SYSTEM_PYTHON) --version): $$(tail -n 1 $(BLENDER_VENV)/pip.log)" \
	    > $(BLENDER_VENV)/UNAVAILABLE; cat $(BLENDER_VENV)/UNAVAILABLE >&2; fi

blender-venv: $(BLENDER_VENV)/.installed

# sim -> foam -> export -> render; run it again after an interruption and it resumes (docs/run.md)
demo: venv
	$(VENV)/bin/foamfx run $(SCENE) --preset $(PRESET) --out $(OUT)

test: venv blender-venv
	$(PY) -m pytest $(PYTEST_ARGS)

test-fast: venv
	$(PY) -m pytest -m "not slow" $(PYTEST_ARGS)

bench: venv
	$(PY) -m benchmarks all --json out/bench.json

clean:
	rm -rf out .pytest_cache
	find . -name __pycache__ -prune -exec rm -rf {} +
