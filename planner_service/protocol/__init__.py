"""The contract of PROTOCOL.md: the plan request, the error codes, the limits. Imports nothing else of ours."""

from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.requests import PlanRequest, parse_plan_request

__all__ = ["ErrorCode", "PlanRequest", "PlanningError", "parse_plan_request"]
