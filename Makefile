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

.PHONY: setup run test test-all test-fast lint bench bench-long figures clean help

help:
	@echo "make run    - set up, then start tyre_wave_node with $(CONFIG)"
	@echo "make test   - set up, then run the test suite but its long tests (marked long) and the colcon build"
	@echo "make test-all - the same with the long tests (what .ci/run runs, before the colcon build)"
	@echo "make lint   - ruff (flake8 + pep257 rules, import order) and mypy (mypy.ini)"
	@echo "make bench  - every ratio of bench/README.md's table with its floor, quick settings (minutes)"
	@echo "make bench-long - the soak, the continuity sweep, the full scaling and the other benchmarks (long)"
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

# Benchmarks, not tests (bench/README.md). make bench: each ratio of the table against its floor, quick settings;
# a script not there is named and skipped, a failed one named; the exit code is 1 if any failed.
BENCH_QUICK := \
	"bench_startup.py --pairs 15" \
	"bench_node.py --floor-ratio --pairs 5" \
	"bench_node.py --quick" \
	"bench_estimator.py --seconds 5 --pairs 5" \
	"bench_estimator.py --node-ratio --seconds 5 --pairs 5" \
	"bench_hubforce.py --rounds 5 --repeat 3" \
	"bench_surrogate.py --quick --random 0" \
	"bench_time_domain.py --seconds 5 --ratio-seconds 10 --pairs 5" \
	"bench_cli_output.py --pairs 5" \
	"bench_validate.py --ratio-only --pairs 5" \
	"bench_scaling.py --sizes 1000 3000 --pairs 5" \
	"bench_campaign.py --pairs 5"
# make bench-long: the soak (100 000 spectra, 20 clients), the continuity sweep, scaling to 30 000 spectra, the rest.
BENCH_LONG := \
	"bench_soak.py --count 100000 --clients 20" \
	"bench_continuity.py" \
	"bench_scaling.py" \
	"bench_validate.py" \
	"bench_drop_behind.py" \
	"bench_sidewall.py" \
	"bench_allocator.py" \
	"bench_surrogate_node.py" \
	"bench_service_clients.py" \
	"bench_estimator_fuzz.py"

define run_benches
	@failed=""; for entry in $(1); do set -- $$entry; script=bench/$$1; shift; \
	  if [ ! -f $$script ]; then echo "== $$script: not there, skipped"; continue; fi; \
	  echo "== $$script $$*"; $(PY) $$script "$$@" || failed="$$failed $$script"; done; \
	  if [ -n "$$failed" ]; then echo "== failed:$$failed"; exit 1; fi
endef

bench: setup
	$(call run_benches,$(BENCH_QUICK))

bench-long: setup
	$(call run_benches,$(BENCH_LONG))

figures: setup
	$(VENV)/bin/tyre-wave figures --config $(CONFIG) --out figures

clean:
	rm -rf $(VENV) build install log .pytest_cache .ruff_cache .mypy_cache
