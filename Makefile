# tyre_wave_ros: the two commands a newcomer needs are `make run` and `make test`.
# Both set everything up first (tools/setup_env.sh: .venv with pinned ROS 2 Jazzy
# wheels, the interface package built into it, this package installed); set-up is
# skipped while nothing it depends on has changed.

VENV   := .venv
PY     := $(VENV)/bin/python
CONFIG ?= config/default_tyre.yaml
PYTEST_ARGS ?=
# pytest-xdist workers for make test, each with its own ROS domain: two per CPU, since the tests spend much of
# their time waiting for subprocesses, DDS discovery and timeouts.
# --no-loadscope-reorder: modules go out in the conftest's order (longest first); xdist's default sorts them by
# number of tests, which would send the one-test colcon build, one of the longest, last: the tail of the run.
TEST_JOBS ?= $(shell echo $$(( $$(nproc 2>/dev/null || echo 1) * 2 )))

.PHONY: setup run test test-all test-fast lint bench figures clean help

help:
	@echo "make run    - set up, then start tyre_wave_node with $(CONFIG)"
	@echo "make test   - set up, then run the test suite but its long tests (marked long) and the colcon build"
	@echo "make test-all - the same with the long tests (what .ci/run runs, before the colcon build)"
	@echo "make lint   - ruff (flake8 + pep257 rules, import order) and mypy (mypy.ini)"
	@echo "make bench  - benchmarks in bench/ (not tests)"
	@echo "make figures - the paper's figures from the model into figures/"
	@echo "make clean  - remove .venv and build outputs"

setup:
	@bash tools/setup_env.sh

run: setup
	$(VENV)/bin/tyre_wave_node --ros-args --params-file $(CONFIG)

# SETUP_TEST_BYTECODE=1: the set-up also caches the test modules as pytest rewrites them (tools/setup_env.sh, 4b).
test:
	@SETUP_TEST_BYTECODE=1 bash tools/setup_env.sh
	$(PY) -m pytest -n $(TEST_JOBS) --dist loadfile --no-loadscope-reorder -m "not colcon and not long" $(PYTEST_ARGS)

# Everything make test runs, then the long tests (marked long), as .ci/run does; the colcon build: pytest -m colcon.
test-all:
	@SETUP_TEST_BYTECODE=1 bash tools/setup_env.sh
	$(PY) -m pytest -n $(TEST_JOBS) --dist loadfile --no-loadscope-reorder -m "not colcon" $(PYTEST_ARGS)

test-fast:
	@SETUP_TEST_BYTECODE=1 bash tools/setup_env.sh
	$(PY) -m pytest -n $(TEST_JOBS) --dist loadfile --no-loadscope-reorder -m "not slow and not colcon and not long" $(PYTEST_ARGS)

# ruff with ruff.toml; mypy with mypy.ini, which names the files and each package's level (strict for most).
lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

# Benchmarks, not tests (bench/README.md): every bench/bench_*.py in turn, the soak included.
bench: setup
	@for b in bench/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

figures: setup
	$(VENV)/bin/tyre-wave figures --config $(CONFIG) --out figures

clean:
	rm -rf $(VENV) build install log .pytest_cache .ruff_cache .mypy_cache
