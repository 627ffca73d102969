"""The staged solve (planning/staged_solve.py): which first path the optimiser starts from, and when
the convergence rule (planning/termination.py) starts counting."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from planner_service.planning.guidance import Corridor
from planner_service.planning.maps import load_map
from planner_service.planning.pipeline import Planning
from planner_service.planning.staged_solve import StagedSolve
from planner_service.planning.termination import FROM_A_GOOD_PATH, Convergence
from planner_service.protocol.requests import parse_plan_request
from tests.conftest import CLASSIC, MAPS

BUILDING = {"map": "building", "start": [1.5, 1.5, 0.0], "goal": [13.5, 13.5]}


def test_a_path_found_before_the_optimiser_starts_the_count():
    """Without a path of its own the optimiser has nothing to converge on. Counted from a path
    handed over at 0.05 s (one as short as the corridor pulled taut: the least stretch is then
    FROM_A_GOOD_PATH, not 0.1 s), it has converged once that passes without a 0.5% improvement
    on it; an improvement on it keeps it going, and its own worse first path is none."""
    alone = Convergence()
    assert not alone.observe(0.2, math.inf)
    assert not Convergence().observe(0.2, 10.0)  # its own first path: 0.1 s must pass from it
    idle = Convergence()
    idle.start_from(0.05, 10.0)
    assert not idle.observe(0.05 + 0.9 * FROM_A_GOOD_PATH, math.inf)  # too soon to tell
    assert idle.observe(0.05 + 1.1 * FROM_A_GOOD_PATH, math.inf)  # and no better path
    improving = Convergence()
    improving.start_from(0.05, 10.0)
    assert not improving.observe(0.07, 11.0)  # the optimiser's own first path, longer: no improvement ...
    assert improving.history == [(0.05, 10.0)]  # ... and not recorded
    assert not improving.observe(0.09, 9.0)
    assert not improving.observe(0.05 + 1.1 * FROM_A_GOOD_PATH, 9.0)  # 10% better within the stretch


def solve(request: dict, yaml_name: str) -> tuple[StagedSolve, object]:
    """The staged solve of a request without a seed, run in this process."""
    planning = Planning(parse_plan_request(request), {"m": load_map(MAPS / yaml_name)}["m"])
    staged = StagedSolve(planning.problem.set_up(), time.perf_counter())
    return staged, staged.run()


@pytest.fixture(scope="module")
def classic_solve():
    return solve({**CLASSIC, "motion": "dubins", "time_limit": 5.0}, "turtlebot3_world.yaml")


def test_after_the_trees_first_path_the_lattice_searches_on_and_the_shorter_is_handed_over(classic_solve):
    """On turtlebot3_world RRT-Connect finds its path first; Hybrid-A* then searches on, and the
    shorter of the two, simplified, is handed over (RRT-Connect's wanders: 6-11 m, the lattice's
    about 4.5 m). Both stay candidates for the answer, as the hand-over simplified them."""
    staged, solved = classic_solve
    length = staged.problem.length
    assert solved.first_path_by == "RRTConnect"
    assert staged.lattice is not None and staged.lattice.path is not None
    shortened = list(staged.shortened.values())
    assert len(shortened) == 2
    assert all(any(path is short for path, _ in solved.found) for short in shortened)
    assert solved.simplified == shortened
    assert min(map(length, shortened)) < 1.06 * 4.328  # the best known Dubins length of the query


def test_only_a_first_path_as_short_as_the_corridor_pulled_taut_starts_the_count(classic_solve):
    """The building's first path, simplified, is shorter than its grid corridor pulled taut: the
    rule counts from it. Against a corridor as short as the straight line no first path is, and
    the rule waits for the optimiser's own."""
    staged, _ = solve({**BUILDING, "motion": "dubins", "time_limit": 5.0}, "building.yaml")
    corridor = staged._corridor()
    assert staged.handed_over_at is not None and staged.handed_over_at[1] <= corridor.length
    classic, _ = classic_solve
    straight = np.array([CLASSIC["start"][:2], CLASSIC["goal"][:2]], float)
    again = StagedSolve(classic.problem, time.perf_counter())
    again._hand_over(list(classic.shortened.values()), Corridor(np.column_stack([straight, [0.0, 0.0]]), straight))
    assert again.handed_over_at is None
