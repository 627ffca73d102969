PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install bytecode docs test lint demo demo-explore demo-ros2 demo-nav2 bench bench-suite bench-slam bench-slam-real bench-chaos maps clean

install: $(STAMP)

# uv resolves and installs the same versions as pip, about four times faster (16 s against 63 s
# on a machine with an empty cache); pip takes over if uv cannot be had. uv does not compile
# bytecode unless told, and where PYTHONDONTWRITEBYTECODE is set (as on our CI machines) nothing
# ever caches it: every process the suite starts then compiled numpy, scipy and pydantic again,
# 2.0 CPU-s to import the service instead of 1.0. Compiling at install costs 7 s once.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet "uv>=0.5" && \
		$(BIN)/python -m uv pip install --quiet --compile-bytecode --python $(BIN)/python -e ".[test,docs]" || \
		$(BIN)/python -m pip install --quiet -e ".[test,docs]"
	touch $(STAMP)

# The suite waits on processes (drives in real time, outages, process starts) as much as it
# computes: six workers on two cores keep both busy (four left 10-20% idle over the second half:
# 260-285 s of pytest against 246 s with six, same machine); the modules whose fixtures start
# processes for all their tests are each kept on one worker (xdist_group).
TEST_WORKERS ?= 6

test: install lint bytecode
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup

# Our own sources are not in site-packages, so the install does not compile them either: under
# PYTHONDONTWRITEBYTECODE each of the suite's ~350 processes compiled them again (0.1 CPU-s each,
# 0.2 for a service and its forkserver). compileall writes only what changed, whatever that says.
# The tests are compiled by pytest itself (it rewrites their asserts, into files of its own): one
# collection here saves each of the four xdist workers doing it again (5.3 CPU-s a collection
# without them, 2.3 with).
bytecode: install
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m compileall -q planner_service clients
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest --collect-only -q -p no:xdist > /dev/null

lint: install
	$(BIN)/ruff check .

# The site, with the benchmark tables written from docs/*.json first (tests/test_docs.py builds it
# the same way, strictly, in make test).
docs: install
	$(BIN)/python docs/make_tables.py
	$(BIN)/mkdocs build --strict

demo: install
	$(BIN)/planner-service demo

demo-explore: install
	$(BIN)/planner-service demo --explore

demo-ros2: install
	$(BIN)/planner-service demo --ros2

demo-nav2: install
	$(BIN)/planner-service demo --nav2 --bag demo_nav2_bag

bench: install
	$(BIN)/planner-service bench --map turtlebot3_world --start -1.5 -1.5 0 --goal 1.5 1.5 \
	    --planners rrt,rrtstar,informed_rrtstar --motion holonomic --runs 40 --time-limit 1.0 --no-simplify \
	    --clearance 0

bench-suite: install
	$(BIN)/planner-service bench --suite --runs 40 --json suite-results.json --plot suite-plots

bench-slam: install
	$(BIN)/planner-service bench --slam --runs 20 --solvers --json slam-results.json --plot slam-plots

bench-slam-real: install
	$(BIN)/planner-service bench --slam --real --ablation --json docs/slam-real-results.json --plot docs

bench-chaos: install
	$(BIN)/planner-service bench --chaos --json chaos-results.json

maps: install
	$(BIN)/python maps/make_maps.py

clean:
	rm -rf $(VENV) build *.egg-info
