"""The staged solve (planning/staged_solve.py): which first path the optimiser starts from, and when
the convergence rule (planning/termination.py) starts counting."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from ompl import geometric as og

from planner_service.planning.guidance import Corridor
from planner_service.planning.maps import load_map
from planner_service.planning.pipeline import Planning
from planner_service.planning.postprocess import simplify
from planner_service.planning.staged_solve import GOOD_PATH_SLACK, StagedSolve
from planner_service.planning.termination import FROM_A_GOOD_PATH, Convergence
from planner_service.protocol.requests import parse_plan_request
from tests.conftest import CLASSIC, MAPS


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


class Recording(StagedSolve):
    """The staged solve, keeping the first paths as found, before the hand-over shortens them."""

    firsts: list = []

    def _hand_over(self, first_paths, corridor, reaches_goal):
        self.firsts = list(first_paths)
        return super()._hand_over(first_paths, corridor, reaches_goal)


def solve(request: dict, yaml_name: str) -> tuple[Recording, object]:
    """The staged solve of a request without a seed, run in this process."""
    planning = Planning(parse_plan_request(request), load_map(MAPS / yaml_name))
    staged = Recording(planning.problem.set_up(), time.perf_counter())
    return staged, staged.run()


@pytest.fixture(scope="module")
def classic_solve():
    return solve({**CLASSIC, "motion": "dubins", "time_limit": 5.0}, "turtlebot3_world.yaml")


def test_after_the_trees_first_path_the_lattice_searches_on_and_the_shorter_is_handed_over(classic_solve):
    """On turtlebot3_world RRT-Connect finds its path first (in its first turn: the lattice has not
    run); Hybrid-A* then searches on, and the shorter of the two, simplified, is handed over
    (RRT-Connect's wanders: 6-11 m, the lattice's about 4.5 m): the reply's first_path_by names
    it, and the hand-over's copy leads the candidates for the answer, shortened already."""
    staged, solved = classic_solve
    length = staged.problem.length
    assert staged.lattice is not None and staged.lattice.path is not None
    tree_path, lattice_path = staged.firsts
    assert length(lattice_path) < length(tree_path)
    assert solved.first_path_by == "lattice" and solved.shortened >= 1 and solved.found[0][1]
    assert length(solved.found[0][0]) <= length(lattice_path)
    assert length(solved.found[0][0]) < 1.06 * 4.328  # the query's best known Dubins length


def test_the_hand_over_shortens_the_shortest_first_path_first_and_the_others_only_while_none_is_good(classic_solve):
    """Shortening RRT-Connect's path as well costs 10-20 ms with Reeds-Shepp motion; once the
    lattice's, shortened, is within GOOD_PATH_SLACK of the corridor pulled taut, RRT-Connect's is
    left alone (and is no candidate for the answer). Each copy says whether the simplifier
    finished on it in its time (then the reply does not shorten it again)."""
    staged, _ = classic_solve
    problem = staged.problem
    tree_path, lattice_path = staged.firsts
    good = straight_corridor(problem.length(lattice_path))  # shortening never lengthens: its copy is good
    for corridor, shortened in ((good, [1]), (straight_corridor(1.0), [1, 0])):
        again = StagedSolve(problem, time.perf_counter())
        _, copies, chosen = again._hand_over([tree_path, lattice_path], corridor, True)
        assert [i for i, _, _ in copies] == shortened and chosen == 1
        assert all(finished for _, _, finished in copies)  # a few ms, of HAND_OVER_SIMPLIFY x 5 s
        assert (again.handed_over_at is not None) == (corridor is good)


def test_the_reply_shortens_a_path_only_where_it_beats_the_copies_by_the_convergence_margin(classic_solve):
    """After the solve, a candidate is shortened when it is at least Convergence.by (0.5%) shorter
    than every copy the hand-over's simplifier finished on, and left as it is otherwise."""
    staged, solved = classic_solve
    problem = staged.problem
    copy, tree_path = solved.found[0][0], staged.firsts[0]  # the lattice's copy, RRT-Connect's path
    assert problem.length(tree_path) > problem.length(copy) / (1 - Convergence.by)
    candidates = [copy, tree_path]
    simplify(problem, candidates, shortened=1)
    assert candidates[1] is tree_path
    candidates = [tree_path, copy]  # as if RRT-Connect's were the copy: the lattice's beats it
    simplify(problem, candidates, shortened=1)
    assert candidates[0] is tree_path and candidates[1] is not copy


def straight_corridor(length: float) -> Corridor:
    """A corridor whose taut path is a straight line of ``length`` (its middle line the same)."""
    taut = np.array([[0.0, 0.0], [length, 0.0]])
    return Corridor(np.column_stack([taut, [0.0, 0.0]]), taut)


def test_only_a_path_to_the_goal_about_as_short_as_the_corridor_pulled_taut_starts_the_count(classic_solve):
    """The count starts from a path handed over when it reaches the goal and is no longer than
    GOOD_PATH_SLACK x the corridor, as the reply would answer with it: shortened, or without the
    request's simplify as the planner found it."""
    staged, solved = classic_solve
    problem = staged.problem
    shortened = solved.found[0][0]  # the hand-over's copy, to the goal
    taut = problem.length(shortened) / GOOD_PATH_SLACK  # the corridor's length it just meets
    for corridor, reaches_goal, counts in ((straight_corridor(taut + 0.01), True, True),
                                           (straight_corridor(taut - 0.01), True, False),
                                           (straight_corridor(100.0), False, False)):
        again = StagedSolve(problem, time.perf_counter())
        again._hand_over([shortened], corridor, reaches_goal)
        assert (again.handed_over_at is not None) == counts
    raw = StagedSolve(problem.__class__(parse_plan_request({**CLASSIC, "motion": "dubins", "simplify": False}),
                                        problem.map).set_up(), time.perf_counter())
    long_path = staged.firsts[0]
    raw._hand_over([long_path], straight_corridor(problem.length(long_path) / GOOD_PATH_SLACK - 0.01), True)
    assert raw.handed_over_at is None  # its copy may be shorter, but the reply would answer with it as found


def test_a_previous_path_valid_only_part_of_the_way_does_not_stop_the_optimiser():
    """A previous path cut short by the map is handed over (the optimiser grows along it) but does
    not reach the goal: it must not start the count, or the plan stops with no path."""
    request = {"map": "maze", "start": [0.4, 0.4, 0.0], "goal": [3.6, 3.6], "motion": "holonomic",
               "planner": "informed_rrtstar_corridor", "time_limit": 3.0,
               "previous_path": [[0.4, 0.4, 0.0], [0.6, 0.4, 0.0], [0.8, 0.4, 0.0]]}
    staged, solved = solve(request, "maze.yaml")
    assert staged.handed_over_at is None
    assert any(exact for _, exact in solved.found)


def test_a_first_path_that_meets_the_target_length_is_the_answer_at_once():
    """RRT-Connect's first path meets a generous target: no lattice search after it, no optimiser."""
    staged, solved = solve({**CLASSIC, "motion": "dubins", "target_length": 100.0}, "turtlebot3_world.yaml")
    assert solved.stopped == "target_length" and solved.first_path_by == "RRTConnect"
    assert staged.lattice is None and solved.planner is not None and type(solved.planner).__name__ == "RRTConnect"


class ThroughThePillar:
    """Stands in for a simplifier whose result has a motion through an obstacle (OMPL's, on 1 in
    about 170 of the maze's Reeds-Shepp plans): it moves the middle state onto the pillar."""

    def simplify(self, path, seconds):
        path.getState(1).setX(0.0)
        path.getState(1).setY(0.0)


def test_a_simplified_path_that_a_motion_of_crosses_a_wall_is_not_taken():
    """The simplifier takes some of its shortcuts as valid without asking the validator (pieces of
    a path's curves, which a Reeds-Shepp solver may give otherwise). So a simplified copy is taken
    only if every motion of it passes the validator; else the path stays as it was."""
    problem = Planning(parse_plan_request({**CLASSIC, "motion": "reeds_shepp"}),
                       load_map(MAPS / "turtlebot3_world.yaml")).problem.set_up()
    path = og.PathGeometric(problem.si)
    for pose in ((-0.55, 0.0, 0.0), (0.0, -0.55, 0.0), (0.55, 0.0, 0.0)):  # round the pillar at (0, 0)
        path.append(problem.model.state(*pose))
    assert problem.path_valid(path)
    assert problem.simplified(path, 0.1, ThroughThePillar()) is path
    assert problem.model.xy(path.getState(1)) == (0.0, -0.55)  # the copy was changed, not the path
    shortened = problem.simplified(path, 0.1)
    assert problem.path_valid(shortened) and problem.length(shortened) <= problem.length(path)


# A path a plan of the forest's with the clearance margin found (a robot that turns in place): OMPL's
# simplifier, given it, returned a path with a motion the validator refuses (2.3 m across the trees)
# about one time in nine.
FOREST_PATH = [(0.5, 2.0), (0.88062, 2.01868), (1.45661, 2.04981), (1.808, 2.06883), (2.17912, 2.07372),
               (2.47029, 1.80695), (2.57056, 1.75374), (2.70606, 1.69699), (3.02873, 1.68788), (3.08708, 1.42094),
               (3.07107, 1.35889), (3.41695, 1.17848), (4.15024, 1.21803), (4.73949, 1.23267), (5.12679, 1.54132),
               (5.22754, 1.6758), (5.41004, 1.961)]


def test_a_shortened_path_is_one_the_validator_accepts_whatever_the_simplifier_returns():
    """Each copy the simplifier shortens is checked motion by motion, for a robot that turns in
    place as for a car: once such a path was the reply, through a tree. 60 tries: all valid."""
    from planner_service.planning.problem import Problem

    request = parse_plan_request({"map": "forest", "start": [0.5, 2.0, 0.0], "goal": [5.5, 2.0], "motion": "holonomic"})
    problem = Problem(request, load_map(MAPS / "forest.yaml"), 0.053906).set_up()
    path = og.PathGeometric(problem.si)
    for x, y in FOREST_PATH:
        path.append(problem.model.state(x, y))
    assert problem.path_valid(path)
    for _ in range(60):
        shortened = problem.simplified(path, 0.4)
        assert problem.path_valid(shortened)
