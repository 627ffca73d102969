"""Every planner name we advertise, with every motion model: it plans (a path the independent
checker accepts) or it is refused up front with ``unknown_planner`` and the reason.

Each planner plans each motion in a process of its own (forked from one that imported everything
once), so a crash inside OMPL fails one case instead of the suite; an alarm in that process catches
a planner that ignores its time limit.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from planner_service.planning.planners import MOTIONS, OMPL_PLANNERS, OPTIMIZING, REGISTRY, UNSUPPORTED
from tests.conftest import CLASSIC, TB3_YAML
from tests.exact_geometry import check_path

# The planners are planned once for the module (one process importing OMPL once): one worker.
pytestmark = pytest.mark.xdist_group("test_planners")

# An optimiser's time limit: a converging one stops sooner; the others need a first path within it,
# and under the suite's load on a slow afternoon 0.3 s was once too little for BITstar with
# Reeds-Shepp (seeded, it finds one in about 0.25 s on an idle machine).
TIME_LIMIT = 1.0
# A planner stops at its first path shorter than this (the classic query's shortest is 4.24 m): what
# is judged is that it plans a valid path, and the time an optimiser (or PRM, which grows its
# roadmap to the time limit) would spend improving it is not.
TARGET_LENGTH = 8.0
FIRST_PATH_LIMIT = 3.0  # for planners that stop at their first path: it costs nothing when they find one
PER_MOTION = FIRST_PATH_LIMIT + 3.0 + 1.0  # the longest time limit, the worker pool's deadline grace, a fresh process

# Each planner's plan of each motion runs in a child forked before any planning (OMPL takes the seed
# only there): a crash inside OMPL kills that child alone, and the imports are paid once for all
# planners (a seeded plan in a process that already planned would start a forkserver of its own).
PLAN_EACH_MOTION = """
import json, os, signal, sys, traceback
from ompl import util as ou
ou.setLogLevel(ou.LogLevel.LOG_NONE)
from planner_service.planning.catalog import resolve_map
from planner_service.planning.pipeline import plan
from planner_service.protocol.errors import PlanningError
from planner_service.protocol.requests import parse_plan_request
import scipy.spatial  # as a service's forkserver preloads it: else each child imports it (0.2 s)
requests, motions, alarm = json.loads(sys.argv[1]), json.loads(sys.argv[2]), int(sys.argv[3])
world = resolve_map(requests[0]["map"])
world.clearance(False)  # built once here, not again in every child
world.exact_clearance(False)
for request in requests:
    for motion in motions:
        said = {"planner": request["planner"], "motion": motion}
        sys.stdout.flush()
        child = os.fork()
        if child == 0:
            signal.alarm(alarm)  # a planner that ignores its time limit dies here, not orphaned
            code = 0
            try:
                reply = plan(parse_plan_request({**request, "motion": motion}), {world.name: world}).reply.wire()
                print(json.dumps({**said, "reply": reply}), flush=True)
            except PlanningError as e:
                print(json.dumps({**said, "error": e.to_dict()["error"]}), flush=True)
            except BaseException:
                traceback.print_exc()
                code = 1
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(code)
        _, status = os.waitpid(child, 0)
        if status != 0:
            print(json.dumps({**said, "crashed": f"wait status {status}"}), flush=True)
"""
PLANNERS = list(REGISTRY) + list(OMPL_PLANNERS)


def planner_request(planner: str) -> dict:
    optimizing = planner in REGISTRY and REGISTRY[planner].optimizing or planner in OPTIMIZING
    # Seeded, so a run is reproducible; a planner that stops at its first path gets more time,
    # which costs nothing when it finds one (BFMT with Reeds-Shepp misses a quarter of 0.3 s runs,
    # and under the suite's load it once took more than 1 s). The shortest path: these are the
    # planners' own tests (a clearance margin's plan would take part of the short time first).
    return {**CLASSIC, "planner": planner, "time_limit": TIME_LIMIT if optimizing else FIRST_PATH_LIMIT,
            "target_length": TARGET_LENGTH, "seed": 7, "clearance": {"weight": 0}}


@pytest.fixture(scope="module")
def outcomes() -> dict[tuple[str, str], dict]:
    """Every planner with every motion, planned once for the module: (planner, motion) -> outcome."""
    run = subprocess.run([sys.executable, "-c", PLAN_EACH_MOTION, json.dumps([planner_request(p) for p in PLANNERS]),
                          json.dumps(MOTIONS), str(math.ceil(2 * PER_MOTION))],
                         capture_output=True, text=True, timeout=PER_MOTION * len(MOTIONS) * len(PLANNERS) + 10)
    assert run.returncode == 0, run.stderr[-2000:]
    return {(o["planner"], o["motion"]): o for o in map(json.loads, run.stdout.splitlines())}


@pytest.mark.parametrize("planner", PLANNERS)
def test_each_planner_plans_or_is_refused_with_each_motion(planner, outcomes):
    request = planner_request(planner)
    for motion in MOTIONS:
        outcome = outcomes.get((planner, motion))
        assert outcome is not None and "crashed" not in outcome, f"{planner} with {motion}: {outcome}"
        ompl_class = REGISTRY[planner].ompl_class if planner in REGISTRY else planner
        if (ompl_class, motion) in UNSUPPORTED:
            assert outcome["error"]["code"] == "unknown_planner", outcome
            assert UNSUPPORTED[ompl_class, motion] in outcome["error"]["message"]
        else:
            assert "reply" in outcome, f"{planner} with {motion}: {outcome}"
            assert outcome["reply"]["status"] == "exact"
            check_path(outcome["reply"], {**request, "motion": motion}, TB3_YAML)


# OMPL's KPIECE planners ask the motion validator for the last valid state of a motion that fails
# (checkMotion's lastValid). OMPL 2.0.1's Python bindings never pass it to a Python validator: the
# three-argument call runs the two-argument one and leaves lastValid as the planner set it (0.0,
# std::pair's zero), so a failed motion's valid part is dropped, never an unchecked state kept.
KPIECE_RUNS = """
import json, sys
from ompl import util as ou
ou.setLogLevel(ou.LogLevel.LOG_NONE)
from planner_service.planning import validity
arities = {2: 0, 3: 0}
check = validity.ArcMotionValidator.checkMotion
def counting(self, s1, s2, *last_valid):
    arities[2 + len(last_valid)] += 1
    return check(self, s1, s2, *last_valid)
validity.ArcMotionValidator.checkMotion = counting
from planner_service.planning.catalog import resolve_map
from planner_service.planning.pipeline import plan
from planner_service.protocol.errors import PlanningError
from planner_service.protocol.requests import parse_plan_request
for request in map(json.loads, sys.argv[1:]):
    world = resolve_map(request["map"])
    try:
        print(json.dumps({"reply": plan(parse_plan_request(request), {world.name: world}).reply.wire()}), flush=True)
    except PlanningError as e:
        print(json.dumps({"error": e.to_dict()["error"]}), flush=True)
print(json.dumps({"arities": arities}))
"""
KPIECE_QUERIES = [(CLASSIC, TB3_YAML),
                  ({"map": "maze", "start": [0.4, 0.4, 0.0], "goal": [3.6, 3.6], "goal_tolerance": 0.1,
                    "robot_radius": 0.0525}, TB3_YAML.parent / "maze.yaml")]


@pytest.mark.parametrize("planner", ["KPIECE1", "BKPIECE1", "LBKPIECE1"])
def test_kpiece_planners_paths_are_valid_with_every_motion_they_are_offered_with(planner):
    """Each path judged by the exact checker (3 runs x 2 maps x each allowed motion); a run that
    finds nothing in its time is allowed, a path through a wall is not."""
    cases = [({**query, "planner": planner, "motion": motion, "time_limit": 0.6}, yaml)
             for motion in MOTIONS if (planner, motion) not in UNSUPPORTED
             for query, yaml in KPIECE_QUERIES for _ in range(3)]
    run = subprocess.run([sys.executable, "-c", KPIECE_RUNS, *(json.dumps(r) for r, _ in cases)],
                         capture_output=True, text=True, timeout=2.0 * len(cases) + 20)
    assert run.returncode == 0, run.stderr[-500:]
    *outcomes, counted = map(json.loads, run.stdout.splitlines())
    solved = 0
    for (request, yaml), outcome in zip(cases, outcomes, strict=True):
        if "error" in outcome:
            assert outcome["error"]["code"] == "no_solution", outcome
            continue
        check_path(outcome["reply"], request, yaml)
        solved += 1
    assert solved >= len(cases) // 2
    assert counted["arities"]["3"] == 0 and counted["arities"]["2"] > 0, \
        "the bindings now pass lastValid: fill it in ArcMotionValidator.checkMotion"
