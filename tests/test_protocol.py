"""Plan requests: defaults as PROTOCOL.md says, and a specific invalid_request for every bad one."""

from __future__ import annotations

import json

import pytest

from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.requests import parse_plan_request

GOOD = {"map": "turtlebot3_world", "start": [-1.5, -1.5, 0.0], "goal": [1.5, 1.5]}


def test_defaults_are_the_contracts():
    r = parse_plan_request(json.dumps(GOOD).encode())
    assert (r.goal_tolerance, r.planner, r.motion, r.turning_radius, r.robot_radius, r.time_limit) == \
        (0.1, "informed_rrtstar", "dubins", 0.2, 0.0525, 1.0)
    assert r.target_length is None and r.seed is None and r.simplify is True
    assert r.waypoint_spacing == 0.05 and r.unknown_is_free is False
    assert r.goal_yaw is None
    assert parse_plan_request({**GOOD, "goal": [1, 2, 3]}).goal_yaw == 3.0


def test_integers_are_accepted_where_numbers_are_expected():
    r = parse_plan_request({**GOOD, "start": [0, 0, 0], "time_limit": 2})
    assert r.start == (0.0, 0.0, 0.0) and r.time_limit == 2.0


@pytest.mark.parametrize("payload, words", [
    (b"{not json", "not valid JSON"),
    (b"\xff\xfe", "not UTF-8"),
    (b"[1, 2, 3]", "must be a JSON object"),
    (b'"a string"', "must be a JSON object"),
    (json.dumps({k: v for k, v in GOOD.items() if k != "start"}), "start: required field is missing"),
    (json.dumps({**GOOD, "start": [0, 0]}), "start"),
    (json.dumps({**GOOD, "start": "here"}), "start"),
    (json.dumps({**GOOD, "goal": [1, 2, 3, 4]}), "goal"),
    (json.dumps({**GOOD, "map": 5}), "map"),
    (json.dumps({**GOOD, "time_limit": 0}), "time_limit"),
    (json.dumps({**GOOD, "time_limit": 61}), "time_limit"),
    (json.dumps({**GOOD, "time_limit": "1.0"}), "time_limit"),
    (json.dumps({**GOOD, "robot_radius": -0.1}), "robot_radius"),
    (json.dumps({**GOOD, "turning_radius": 0}), "turning_radius"),
    (json.dumps({**GOOD, "goal_tolerance": 0}), "goal_tolerance"),
    (json.dumps({**GOOD, "seed": 1.5}), "seed"),
    (json.dumps({**GOOD, "seed": -1}), "seed"),
    (json.dumps({**GOOD, "simplify": 1}), "simplify"),
    (json.dumps({**GOOD, "waypoint_spacing": 1e-9}), "waypoint_spacing"),
    (json.dumps({**GOOD, "goal_tolerence": 0.2}), "goal_tolerence: unknown field"),
    (json.dumps({**GOOD, "clearance": {"preferred": -0.1}}), "clearance.preferred"),
    (json.dumps({**GOOD, "clearance": {"preferred": 0.2, "price": 3}}), "clearance.price: unknown field"),
    (json.dumps({**GOOD, "clearance": {"weight": -1}}), "clearance.weight"),
    (json.dumps({**GOOD, "clearance": {"weight": True}}), "clearance.weight"),
    (json.dumps({**GOOD, "clearance": 0.2}), "clearance"),
    (b'{"map": "m", "start": [0, 0, 0], "goal": [1, 1], "clearance": {"preferred": NaN}}', "NaN"),
    (b'{"map": "m", "start": [NaN, 0, 0], "goal": [1, 1]}', "NaN is not a number JSON allows"),
    (b'{"map": "m", "start": [Infinity, 0, 0], "goal": [1, 1]}', "Infinity"),
    (b'{"map": "m", "start": [1e400, 0, 0], "goal": [1, 1]}', "start"),
    (json.dumps({**GOOD, "start": [1e300, 0, 0]}), "start"),
    (b" " * 2_000_000, "larger than"),
])
def test_bad_requests_are_invalid_requests_that_say_what_is_wrong(payload, words):
    with pytest.raises(PlanningError) as info:
        parse_plan_request(payload)
    assert info.value.code is ErrorCode.INVALID_REQUEST
    assert words in info.value.message, info.value.message


def test_error_object_has_the_contracts_shape():
    with pytest.raises(PlanningError) as info:
        parse_plan_request(b"{")
    body = info.value.to_dict()
    assert set(body) == {"error"} and set(body["error"]) == {"code", "message"}
    assert body["error"]["code"] == "invalid_request"
