"""Clients of the planning service: the client library (more to come: robot simulator, controller)."""

from .planner_client import PlanReply, PlannerClient, PlannerError, PlannerTimeout, ServiceUnavailable

__all__ = ["PlanReply", "PlannerClient", "PlannerError", "PlannerTimeout", "ServiceUnavailable"]
