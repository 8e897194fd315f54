# Every target installs what it needs on first use: a fresh clone runs
# `make sweep SPACE=random_dqn` or `make test` directly.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SPACE  ?= smoke
ARGS   ?=
SWEEP  ?=

.PHONY: install sweep plan report smoke test test-deps bench lint format clean

install: $(STAMP)

# torch is installed first and pinned: the CPU build of 2.13.0 is what the
# project is tested with, and an open range would pull a multi-GB CUDA build.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet "torch==2.13.0"
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

sweep: $(STAMP)
	$(BIN)/sweeper run $(SPACE) $(ARGS)

plan: $(STAMP)
	$(BIN)/sweeper plan $(SPACE) $(ARGS)

report: $(STAMP)
	$(BIN)/sweeper report $(SWEEP) $(ARGS)

# The smoke sweep: tiny budgets, two workers, every artifact; well under a
# minute. Run again, it resumes (nothing left to do); `rm -r results/smoke` to redo.
smoke: $(STAMP)
	$(BIN)/sweeper run smoke $(ARGS)

# One test process per core (pytest-xdist), each file's tests in one process, in
# order (their module fixtures, a PostgreSQL server or a Slurm cluster, start once);
# ARGS="-n 0" runs them in this process, as a debugger wants.
test: $(STAMP) test-deps
	$(BIN)/python -m pytest -n auto --dist loadfile $(ARGS)

# The PostgreSQL tests start a real server, the HTML page is checked in a real
# browser, and the cluster test runs a real single-node Slurm: Debian's
# postgresql, chromium, and slurmctld, slurmd, slurm-client and munge packages.
TEST_PACKAGES = $(if $(wildcard /usr/lib/postgresql/*/bin/initdb),,postgresql) \
                $(if $(wildcard /usr/bin/chromium),,chromium) \
                $(if $(wildcard /usr/sbin/slurmctld),,slurmctld) \
                $(if $(wildcard /usr/sbin/slurmd),,slurmd) \
                $(if $(wildcard /usr/bin/sbatch),,slurm-client) \
                $(if $(wildcard /usr/sbin/munged),,munge)
test-deps:
	@if [ -n "$(strip $(TEST_PACKAGES))" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing Debian's $(strip $(TEST_PACKAGES)) for the tests"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(TEST_PACKAGES) >/dev/null; \
	  else \
	    echo "note: $(strip $(TEST_PACKAGES)) not installed and cannot be here; their tests will be skipped"; \
	  fi; \
	fi

# Env steps/s against Stable-Baselines3's DQN, one core per row; SB3 is a
# benchmark-only extra. Writes results/bench/bench.json. Not a test.
bench: $(STAMP)
	$(BIN)/pip install --quiet -e ".[bench]"
	$(BIN)/python bench/run.py $(ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info
