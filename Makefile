# Quick start: `make demo` (the main job) and `make test` (the whole suite).
# Both create .venv on first use and install the project into it.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# The suite also runs the optional engines (Ray, the QP solver, Parquet); the demo needs none.
TEST_STAMP := $(VENV)/.installed-extras
TEST_EXTRAS := [test,solvers,parquet,ray]

.PHONY: demo test bench clean

# The venv, then the project with $(1) (its extras, or nothing): one pip run per target.
define install
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.$(1)'
endef

$(STAMP): pyproject.toml
	$(call install,)
	@touch $(STAMP)

# The suite's install includes the demo's (a first `make test` resolves once, not twice).
$(TEST_STAMP): pyproject.toml
	$(call install,$(TEST_EXTRAS))
	@touch $(STAMP) $(TEST_STAMP)

demo: $(STAMP)
	$(BIN)/python tools/demo.py --plot demo.png

# Two workers: one per core of the smallest CI machine; tests/sitl_server.py gives each its
# own vehicle ports (3 at most).
TEST_WORKERS ?= 2

test: $(TEST_STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist worksteal

bench: $(TEST_STAMP)
	$(BIN)/python tools/bench/sim_speed.py
	$(BIN)/python tools/bench/firmware_speed.py
	$(BIN)/python tools/bench/geometry_speed.py
	$(BIN)/python tools/bench/controller_speed.py
	$(BIN)/python tools/bench/lockstep_speed.py
	$(BIN)/python tools/bench/companion_latency.py
	$(BIN)/python tools/bench/daemon_stages.py
	$(BIN)/python tools/bench/cold_start.py
	$(BIN)/python tools/bench/plan_speed.py
	$(BIN)/python tools/bench/margins.py

clean:
	rm -rf $(VENV) .pytest_cache
