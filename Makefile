# The two commands of the README:
#   make run    install, then run the package's main job: the paper's stack experiment
#   make test   install everything into .venv and run the whole test suite
#   make mutate mutation testing of the core modules (not part of CI; see docs/testing.md)
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip

.PHONY: install test run demo lint mutate clean

$(VENV)/.installed: pyproject.toml constraints/cpu.txt examples/ilrl-sorting/pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	# The CPU build of torch first: a bare `torch` would pull several GB of CUDA.
	$(PIP) install -q -c constraints/cpu.txt torch
	# ray too, so that the Ray backend of `ilrl sweep` is tested on a local instance.
	$(PIP) install -q -c constraints/cpu.txt -e ".[dev,ray]"
	# The example task plugin, so that the tests run it as an installed plugin would be.
	$(PIP) install -q -c constraints/cpu.txt --no-deps -e examples/ilrl-sorting
	# The browser tests drive Debian's chromium (Playwright's own download is not reachable);
	# the test of `ilrl run --gui` opens PyBullet's window on a virtual display (xvfb).
	command -v chromium >/dev/null && command -v xvfb-run >/dev/null || \
		(apt-get update -qq && apt-get install -y -qq chromium xvfb >/dev/null)
	touch $@

install: $(VENV)/.installed

lint: install
	$(PY) -m ruff check src tests benchmarks docs scripts examples
	$(PY) -m ruff format --check src tests benchmarks docs scripts examples

# CI=true: a test that would skip for a missing extra fails instead (tests/conftest.py).
# -p randomly: a random test order, its seed in the header ("Using --randomly-seed=N");
# rerun an order with --randomly-seed=N.
test: install lint
	CI=true $(PY) -m pytest -n 2 -p randomly --durations=15

# Mutation testing (mutmut) of the core modules, each against its own tests:
# make mutate, or make mutate MODULES="kernels decision" MUTATE_ARGS="--max-children 2".
# At the lowest priority (nice 19): it runs for long on a shared machine. Scores: docs/testing.md.
MODULES ?=
MUTATE_ARGS ?=
mutate: install
	nice -n 19 $(PY) scripts/mutate.py $(MODULES) $(MUTATE_ARGS)

run: install
	$(VENV)/bin/ilrl run stack --episodes 150 --seed 0 --out runs/stack-seed0 --force

demo: install
	$(VENV)/bin/ilrl demo

clean:
	rm -rf $(VENV) build dist src/*.egg-info .pytest_cache .ruff_cache
