"""The robot side: a simulated robot with a lidar, the controller, the mapper, and (re-exported
from the service package, whose API it is) the client library."""

from planner_service.service.client import PlannerClient, PlannerError, PlannerTimeout, PlanReply, ServiceUnavailable

__all__ = ["PlanReply", "PlannerClient", "PlannerError", "PlannerTimeout", "ServiceUnavailable"]
