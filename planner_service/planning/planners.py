"""Named planner configurations: an OMPL class plus the settings we give it, per motion model.

Adding a planner is adding an entry. Any other OMPL geometric planner is reachable by its class
name (case-insensitive) with OMPL's defaults. Settings are applied through OMPL's explicit setters
(``planner.params()`` is not usable from Python in OMPL 2.0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ompl import geometric as og

from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.requests import MOTIONS


@dataclass(frozen=True)
class PlannerConfig:
    name: str  # our name, as in requests
    ompl_class: str
    optimizing: bool  # uses its whole time budget unless the target length is reached
    settings: dict[str, dict] = field(default_factory=dict)  # motion model -> {setter: value}
    first_solution: str | None = None  # an OMPL planner run first, for a quick first path
    guided: bool = False  # samples drawn near the grid corridor too (planning/guidance.py)

    def make(self, si, motion: str):
        planner = getattr(og, self.ompl_class)(si)
        for setter, value in {**self.settings.get("*", {}), **self.settings.get(motion, {})}.items():
            if setter == "range_fraction":  # the range as a fraction of the space's extent
                planner.setRange(value * si.getMaximumExtent())
            else:
                getattr(planner, setter)(value)
        return planner


# Informed RRT* for curvature-bound motion: the cost of an iteration is OMPL's nearest-neighbour
# search under Dubins / Reeds-Shepp distances, so fewer, longer extensions (range a third of the
# space's extent rather than OMPL's fifth) and focus search (ordered sampling, pruning) buy more
# path quality per second. Measured with `planner-service bench` (see the README).
CURVED = {"range_fraction": 1 / 3, "setFocusSearch": True}
# RRT*'s neighbours: the k nearest, or those within its radius. Every neighbour costs a distance
# (a Dubins / Reeds-Shepp word, in C++) and a motion check (ours, in Python); with Dubins motion
# OMPL also keeps the tree in a linear list (the distance is one-way, no metric it can index) and
# sorts it for the k nearest with two distances per comparison, half of a run's time (perf,
# 2026-12-18); Reeds-Shepp distances are a metric, indexed (GNAT). Measured on the suite's cases
# (16 seeds at 1 s, 8 converging; same run): with Reeds-Shepp motion the radius holds fewer
# neighbours (12 500 motion checks in 3 s on the classic query against 27 000-30 000, with 30%
# more iterations), gives paths as short or shorter on every case and converges sooner (building
# 0.95 -> 0.46 s, maze 0.45 -> 0.29 s at the median); with Dubins motion it gives longer paths
# (maze 1.012 -> 1.026, forest 1.037 -> 1.061 x the best known): under a one-way distance the
# radius holds fewer useful neighbours.
INFORMED_SETTINGS = {"dubins": CURVED, "reeds_shepp": {**CURVED, "setKNearest": False}}

LATTICE = "lattice"  # first_solution: Hybrid-A*, then RRT-Connect if it finds nothing
TREE_THEN_LATTICE = "tree_then_lattice"  # RRT-Connect and Hybrid-A* take turns (staged_solve.py)

REGISTRY: dict[str, PlannerConfig] = {
    "rrt": PlannerConfig("rrt", "RRT", optimizing=False),
    "rrtstar": PlannerConfig("rrtstar", "RRTstar", optimizing=True),
    # The default: a first path (kept as the fallback) from RRT-Connect, for car-like motion from
    # RRT-Connect and Hybrid-A* taking turns, then Informed RRT* guided along the grid corridor for
    # the rest of the budget (docs/benchmarks.md, "Planning that holds up").
    "informed_rrtstar": PlannerConfig("informed_rrtstar", "InformedRRTstar", optimizing=True,
                                      settings=INFORMED_SETTINGS, first_solution=TREE_THEN_LATTICE, guided=True),
    # Informed RRT* as OMPL has it (uniform samples), and each half of the default on its own.
    "informed_rrtstar_unguided": PlannerConfig("informed_rrtstar_unguided", "InformedRRTstar", optimizing=True,
                                               settings=INFORMED_SETTINGS),
    "informed_rrtstar_corridor": PlannerConfig("informed_rrtstar_corridor", "InformedRRTstar", optimizing=True,
                                               settings=INFORMED_SETTINGS, guided=True),
    "informed_rrtstar_connect": PlannerConfig("informed_rrtstar_connect", "InformedRRTstar", optimizing=True,
                                              settings=INFORMED_SETTINGS, first_solution="RRTConnect"),
    "rrt_corridor": PlannerConfig("rrt_corridor", "RRT", optimizing=False, guided=True),
    # The default with a Hybrid-A* first path (planning/lattice.py) for car-like motion, RRT-Connect's otherwise
    "informed_rrtstar_lattice": PlannerConfig("informed_rrtstar_lattice", "InformedRRTstar", optimizing=True,
                                              settings=INFORMED_SETTINGS, first_solution=LATTICE, guided=True),
}
# Planners the guide may feed: they draw from the goal only to grow toward it, and judge the goal
# by distanceGoal (RRT-Connect, by contrast, roots its goal tree at what sampleGoal returns).
GUIDABLE = {"RRT", "RRTstar", "InformedRRTstar"}

# OMPL geometric planners that plan from a start to a goal on their own.
OMPL_PLANNERS = ("RRT", "RRTConnect", "RRTstar", "InformedRRTstar", "SORRTstar", "BITstar", "AORRTC",
                 "PRM", "PRMstar", "FMT", "BFMT", "KPIECE1", "BKPIECE1", "LBKPIECE1")
# Optimisers whose best cost is read while they run (termination.Convergence): asked mid-run,
# AORRTC's crashes OMPL 2.0.1's bindings (measured), and the others are not needed for the default.
CONVERGES = {"RRTstar", "InformedRRTstar", "SORRTstar"}
OPTIMIZING = {"RRTstar", "InformedRRTstar", "SORRTstar", "BITstar", "AORRTC", "PRMstar"}

# Planner x motion pairs that cannot honour a request, found by running every pair in its own
# process on the classic query (tests/test_planners.py runs the whole table again): refused up
# front with the reason, rather than a crash or a hang in a worker.
CURVED_HANG = "does not stop at its time limit with curved motion (its roadmap thread stalls in OMPL 2.0's bindings)"
# Measured: every motion of their paths that hits an obstacle is clear the other way round.
TWO_TREES_ONE_WAY = ("drives its goal tree's motions the other way round from how it checked them, which Dubins "
                     "motion does not allow (its paths pass through obstacles)")
UNSUPPORTED: dict[tuple[str, str], str] = {
    ("AORRTC", "dubins"): "crashes OMPL 2.0.1 with Dubins motion",
    ("PRM", "dubins"): CURVED_HANG, ("PRM", "reeds_shepp"): CURVED_HANG,
    ("PRMstar", "dubins"): CURVED_HANG, ("PRMstar", "reeds_shepp"): CURVED_HANG,
    ("FMT", "dubins"): "finds no path with Dubins motion (it needs a symmetric distance)",
    ("FMT", "reeds_shepp"): "finds no path with Reeds-Shepp motion, even on easy queries",
    ("BFMT", "dubins"): "finds no path with Dubins motion (its two trees need reversible motion)",
    ("BKPIECE1", "dubins"): TWO_TREES_ONE_WAY,
    ("LBKPIECE1", "dubins"): TWO_TREES_ONE_WAY,
}


def planner_config(name: str, motion: str | None = None) -> PlannerConfig:
    """Our configuration for ``name``, or OMPL's defaults for an OMPL class name; with ``motion``,
    refused if that planner cannot plan with that motion model."""
    config = _find(name)
    if config.guided and config.ompl_class not in GUIDABLE:
        raise AssertionError(f"{config.name}: the guide cannot feed {config.ompl_class}")
    reason = UNSUPPORTED.get((config.ompl_class, motion or ""))
    if reason:
        works = ", ".join(m for m in MOTIONS if (config.ompl_class, m) not in UNSUPPORTED)
        raise PlanningError(ErrorCode.UNKNOWN_PLANNER, f"planner {config.ompl_class} {reason}; "
                                                       f"use it with {works} motion, or another planner")
    return config


def _find(name: str) -> PlannerConfig:
    key = name.strip().lower()
    if key in REGISTRY:
        return REGISTRY[key]
    for config in REGISTRY.values():  # an OMPL class name: that planner, unguided
        if config.ompl_class.lower() == key and not (config.guided or config.first_solution):
            return config
    for cls in OMPL_PLANNERS:
        if cls.lower() == key and hasattr(og, cls):
            return PlannerConfig(cls, cls, optimizing=cls in OPTIMIZING)
    known = ", ".join(list(REGISTRY) + [c for c in OMPL_PLANNERS if hasattr(og, c)])
    raise PlanningError(ErrorCode.UNKNOWN_PLANNER, f"unknown planner {name!r}; known: {known}")
