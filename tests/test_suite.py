"""The benchmark suite's cases (maps/suite.json): well formed, and each solved by the default
request, its paths judged by the independent exact-geometry checker."""

from __future__ import annotations

import json
import math

import pytest

from planner_service.planning.maps import load_map
from planner_service.planning.pipeline import plan
from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.requests import parse_plan_request
from planner_service.tools.suite import load_cases, references, summarize, targets
from tests.conftest import MAPS
from tests.exact_geometry import check_path

CASES = load_cases(MAPS / "suite.json")
SOLVABLE = [c for c in CASES if c.solvable]
SEEDS = (3, 11)
# The suite's time limits are the benchmark's, on an idle machine (bench --suite checks them). Here
# the suite shares two cores with the rest of the tests: where RRT-Connect's first path already
# takes a good part of the second when idle, a 1 s budget would be a timed assertion.
# The warehouse is cold in each seeded plan's fresh process: the default clearance's grids and
# corridors for it take 0.25 s of the second when idle.
LOADED_MACHINE_TIME_LIMIT = {"maze_narrow": 3.0, "warehouse": 3.0}


@pytest.fixture(scope="module")
def maps():
    loaded = {}

    def get(name):
        if name not in loaded:
            loaded[name] = load_map(MAPS / f"{name}.yaml")
        return loaded[name]

    return get


def test_the_suite_has_the_cases_the_issue_asks_for():
    names = {c.name for c in CASES}
    assert {"classic", "maze", "maze_narrow", "building", "forest", "warehouse", "sealed"} <= names
    assert [c.name for c in CASES if not c.solvable] == ["sealed"]


def test_the_warehouse_is_big(maps):
    warehouse = maps("warehouse")
    assert warehouse.width >= 2000 and warehouse.height >= 2000
    xmin, ymin, xmax, ymax = warehouse.bounds
    assert xmax - xmin >= 60 and ymax - ymin >= 60


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_every_case_starts_and_ends_in_free_space_and_has_references(case, maps):
    occupancy_map = maps(case.map)
    field = occupancy_map.clearance()
    for x, y in (case.start[:2], case.goal[:2]):
        assert field.at(x, y) > 0.0525, f"{case.name}: ({x}, {y}) is not free"
    refs = references(case, occupancy_map, {})
    if not case.solvable:
        assert refs["holonomic"] is None, "a sealed goal has no path, so no reference"
        return
    straight = math.dist(case.start[:2], case.goal[:2]) - 0.1
    assert straight <= refs["holonomic"] <= refs["holonomic_grid"]
    dubins = case.dubins_reference
    assert dubins and dubins["found_by"], f"{case.name}: the Dubins reference must say how it was found"
    assert dubins["length"] >= refs["holonomic"] - 1e-6, "a Dubins path is a path: never below the any-angle one"


@pytest.mark.parametrize("motion", ["dubins", "holonomic"])
@pytest.mark.parametrize("case", SOLVABLE, ids=lambda c: c.name)
def test_the_default_request_solves_every_case(case, motion, maps):
    occupancy_map = maps(case.map)
    for seed in SEEDS:
        request = case.request(motion=motion, seed=seed)
        if case.name in LOADED_MACHINE_TIME_LIMIT:
            request["time_limit"] = LOADED_MACHINE_TIME_LIMIT[case.name]
        reply = plan(parse_plan_request(request), {occupancy_map.name: occupancy_map}).reply.wire()
        assert reply["status"] == "exact" and reply["planner"] == "InformedRRTstar"
        step = 0.002 if occupancy_map.width * occupancy_map.height < 1_000_000 else 0.01
        check_path(reply, request, MAPS / f"{case.map}.yaml", step=step)


@pytest.mark.parametrize("motion", ["dubins", "holonomic"])
def test_the_sealed_goal_is_refused_at_once_saying_it_is_cut_off(motion, maps):
    case = next(c for c in CASES if c.name == "sealed")
    occupancy_map = maps(case.map)
    with pytest.raises(PlanningError) as info:
        plan(parse_plan_request(case.request(motion=motion)), {occupancy_map.name: occupancy_map})
    assert info.value.code is ErrorCode.NO_SOLUTION
    assert "cut off" in info.value.message


def test_the_targets_report_a_miss_as_a_miss():
    case = SOLVABLE[0]
    good = [{"ok": True, "first": 0.01, "length": 10.0}] * 40
    slow = [{"ok": True, "first": 0.05, "length": 10.0}] * 39 + [{"ok": False}]
    rows = [summarize(case, "holonomic", "informed_rrtstar", slow, 9.9),
            summarize(case, "holonomic", "RRTConnect", good, 9.9)]
    lines = targets({"cases": [{"name": case.name, "rows": rows}]})
    assert any(line.startswith("met:") and "solved 39/40" in line for line in lines)
    assert any(line.startswith("MISSED:") and "5.00 x RRT-Connect" in line for line in lines)
    assert any(line.startswith("met:") and "1.010 x the reference" in line for line in lines)
    rows[0] = summarize(case, "holonomic", "informed_rrtstar", slow[:38] + [{"ok": False}] * 2, 9.0)
    lines = targets({"cases": [{"name": case.name, "rows": rows}]})
    assert any(line.startswith("MISSED:") and "solved 38/40" in line for line in lines)
    assert any(line.startswith("MISSED:") and "1.111 x the reference" in line for line in lines)


def test_the_suite_file_is_plain_json_a_user_can_edit():
    data = json.loads((MAPS / "suite.json").read_text())
    assert {"name", "map", "start", "goal", "solvable"} <= set(data["cases"][0])
