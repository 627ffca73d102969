"""The planning core: map -> clearance -> validity -> motion model -> OMPL planner -> path.

Nothing here knows zenoh. ``plan`` (in ``pipeline``) ties the pieces together for one request; it
is imported on first use, so reading a map does not load OMPL.
"""

_PIPELINE = ("plan", "Planning", "PlanResult", "check_request")


def __getattr__(name: str):
    if name in _PIPELINE:
        from planner_service.planning import pipeline

        return getattr(pipeline, name)
    raise AttributeError(f"module 'planner_service.planning' has no attribute {name!r}")
