"""The hostile inputs a review found (issue 13), each refused with a contract error that names the
limit, before the work or memory it would cost; the service stays up and keeps serving."""

from __future__ import annotations

import base64
import json
import struct
import zlib

import cv2
import numpy as np
import pytest
import zenoh

from planner_service.planning.catalog import resolve_map
from planner_service.planning.maps import map_from_occupancy_grid, map_from_upload, parse_map_yaml
from planner_service.planning.pipeline import plan
from planner_service.planning.validity import first_invalid_waypoint
from planner_service.protocol.errors import ErrorCode, PlanningError
from planner_service.protocol.limits import MAX_MAP_CELLS, MAX_UPLOAD_BYTES, MAX_VALIDATE_WAYPOINTS, MAX_WAYPOINTS
from planner_service.protocol.requests import parse_plan_request
from planner_service.service.client import PlannerClient, PlannerError
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import endpoint, free_port, service
from tests.conftest import CLASSIC, box_map
from tests.test_service import raw_get

GOOD_YAML = "image: m.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n"


def refused(fn, *args, code: ErrorCode = ErrorCode.INVALID_MAP) -> str:
    with pytest.raises(PlanningError) as info:
        fn(*args)
    assert info.value.code is code, info.value
    return info.value.message


def pgm(pixels: np.ndarray) -> bytes:
    return f"P5\n{pixels.shape[1]} {pixels.shape[0]}\n255\n".encode() + pixels.tobytes()


def png_claiming(width: int, height: int, bit_depth: int = 8, colour_type: int = 0) -> bytes:
    """A small PNG whose header claims width x height (its one IDAT holds a single row)."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, colour_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * (width + 1))) + \
        chunk(b"IEND", b"")


# ---------------------------------------------------------------- map YAML


@pytest.mark.parametrize("key", ["mode", "resolution"])
def test_a_yaml_alias_bomb_is_refused_before_it_expands(key):
    bomb = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n" for p, c in zip("abcdefgh", "bcdefghi"))
    text = bomb + GOOD_YAML.replace(f"{key}: 0.05", "") + f"{key}: *i\n"
    assert "aliases" in refused(parse_map_yaml, text, "bomb.yaml")


def test_numbers_are_read_as_map_server_reads_them():
    meta = parse_map_yaml("image: m.pgm\nresolution: 5e-2\norigin: [-1E1, 2.5e+0, 0]\n", "m.yaml")
    assert meta["resolution"] == 0.05 and meta["origin"] == (-10.0, 2.5, 0.0)


@pytest.mark.parametrize("resolution", ["1000000.0", "1e9", "0.00001", "1" + "0" * 400])
def test_absurd_resolutions_are_refused_with_the_range(resolution):
    message = refused(parse_map_yaml, GOOD_YAML.replace("0.05", resolution), "m.yaml")
    assert "'resolution' must be" in message and len(message) < 200


def test_a_number_with_more_digits_than_python_converts_is_an_invalid_map():
    message = refused(parse_map_yaml, GOOD_YAML.replace("0.05", "1" * 5000), "m.yaml")
    assert "too many digits" in message


def test_a_huge_yaml_is_refused_by_size():
    assert "more than the" in refused(parse_map_yaml, GOOD_YAML + "#" * 100_000, "m.yaml")


# ---------------------------------------------------------------- images


@pytest.mark.parametrize("image", [
    b"P2\n100000 100000\n255\n0 0 0 0\n",  # 30 bytes of ASCII PGM
    b"P5 100000 100000 255\n" + bytes(16),
    png_claiming(30000, 30000),
    png_claiming(10000, 10000),  # 1e8 cells: over the map cell limit
    png_claiming(8000, 8000, bit_depth=16, colour_type=6),  # 16-bit RGBA
])
def test_images_claiming_too_many_pixels_are_refused_from_their_header(image):
    message = refused(map_from_upload, GOOD_YAML, image, "huge")
    assert f"{MAX_MAP_CELLS} cells" in message


def test_a_png_that_lies_about_its_pixels_is_refused_cleanly():
    assert "cannot be decoded" in refused(map_from_upload, GOOD_YAML, png_claiming(3000, 3000), "liar")


def test_other_image_formats_are_refused_by_name():
    ok, jpeg = cv2.imencode(".jpg", box_map())
    assert "neither PGM/PPM nor PNG" in refused(map_from_upload, GOOD_YAML, jpeg.tobytes(), "jpeg")


def test_an_ascii_pgm_and_a_pbm_still_load():
    ascii_pgm = b"P2\n3 3\n255\n0 0 0\n0 254 0\n0 0 0\n"
    m = map_from_upload(GOOD_YAML, ascii_pgm, "ascii")
    assert (m.width, m.height) == (3, 3) and m.cells[1, 1] == 0


# ---------------------------------------------------------------- OccupancyGrid


def grid(width=4, height=3, data=None, **extra) -> dict:
    return {"width": width, "height": height, "resolution": 0.05, "origin": [0, 0, 0],
            "data": [0] * (width * height) if data is None else data, **extra}


def test_a_grid_too_big_is_refused_before_its_data_is_read():
    message = refused(map_from_occupancy_grid, grid(10000, 10000, data=[]), "big")
    assert f"{MAX_MAP_CELLS} cells" in message


@pytest.mark.parametrize("bad", ["5", True, 1.0, 10**400, None, [0]])
def test_grid_data_must_be_integers(bad):
    data = [0] * 11 + [bad]
    assert "integers from -1 to 100" in refused(map_from_occupancy_grid, grid(data=data), "g")


def test_a_grid_whose_data_disagrees_with_its_size_says_both():
    message = refused(map_from_occupancy_grid, grid(data=[0] * 5), "g")
    assert "12 values" in message and "got 5" in message


# ---------------------------------------------------------------- plan requests


def test_a_request_nested_200000_deep_is_an_invalid_request():
    payload = '{"map": "m", "start": ' + "[" * 200_000 + "]" * 200_000 + ', "goal": [1, 1]}'
    message = refused(parse_plan_request, payload, code=ErrorCode.INVALID_REQUEST)
    assert "nested deeper" in message


def test_a_deep_value_in_a_request_gets_a_short_message():
    payload = '{"map": "m", "start": [0, 0, 0], "goal": [1, 1], "planner": ' + "[" * 900 + "]" * 900 + "}"
    message = refused(parse_plan_request, payload, code=ErrorCode.INVALID_REQUEST)
    assert "planner" in message and len(message) < 300


def test_a_goal_tolerance_bigger_than_the_map_allows_is_refused(tb3):
    request = parse_plan_request({**CLASSIC, "goal_tolerance": 1000, "planner": "rrt"})
    message = refused(plan, request, {tb3.name: tb3}, code=ErrorCode.INVALID_REQUEST)
    assert "goal_tolerance" in message and "diagonal" in message


def test_a_vanishing_turning_radius_is_refused_up_front():
    message = refused(parse_plan_request, {**CLASSIC, "motion": "reeds_shepp", "turning_radius": 1e-300},
                      code=ErrorCode.INVALID_REQUEST)
    assert "turning_radius" in message


def test_a_tiny_turning_radius_at_the_limit_still_plans(tb3):
    request = parse_plan_request({**CLASSIC, "motion": "reeds_shepp", "turning_radius": 0.001, "planner": "rrt",
                                  "seed": 3})
    assert plan(request, {tb3.name: tb3}).reply.status == "exact"


def far_map(tmp_path):
    """A 3 km x 3 km map of 10 m cells with a wall at y = 75 m from x = -1000 to 1400 m."""
    img = box_map(300, 300)
    img[142, 50:290] = 0
    (tmp_path / "far.pgm").write_bytes(pgm(img))
    (tmp_path / "far.yaml").write_text("image: far.pgm\nresolution: 10\norigin: [-1500, -1500, 0]\n")
    return resolve_map(str(tmp_path / "far.yaml"))


def test_too_many_waypoints_for_the_straight_line_are_refused_before_planning(tmp_path):
    m = far_map(tmp_path)
    request = parse_plan_request({"map": m.name, "start": [-1400, -1400, 0], "goal": [1400, 1400],
                                  "planner": "rrt", "motion": "holonomic", "waypoint_spacing": 1e-3,
                                  "robot_radius": 5.0, "goal_tolerance": 5.0})
    message = refused(plan, request, {m.name: m}, code=ErrorCode.INVALID_REQUEST)
    assert f"more than the {MAX_WAYPOINTS}" in message and "straight line" in message


def test_too_many_waypoints_for_the_path_found_are_refused_after_planning(tmp_path):
    m = far_map(tmp_path)  # start and goal 140 m apart across the wall: the path around is far longer
    request = parse_plan_request({"map": m.name, "start": [0, 0, 0], "goal": [0, 140], "planner": "rrt",
                                  "motion": "holonomic", "waypoint_spacing": 1e-3, "robot_radius": 5.0,
                                  "goal_tolerance": 5.0, "time_limit": 5.0, "seed": 1})
    message = refused(plan, request, {m.name: m}, code=ErrorCode.INVALID_REQUEST)
    assert "the path found" in message


# ---------------------------------------------------------------- planners x motion models


@pytest.mark.parametrize("planner,motion", [("AORRTC", "dubins"), ("PRM", "dubins"), ("PRMstar", "reeds_shepp"),
                                            ("FMT", "dubins"), ("BFMT", "dubins")])
def test_planners_that_cannot_plan_with_a_motion_model_are_refused_with_the_reason(tb3, planner, motion):
    request = parse_plan_request({**CLASSIC, "planner": planner, "motion": motion})
    message = refused(plan, request, {tb3.name: tb3}, code=ErrorCode.UNKNOWN_PLANNER)
    assert planner in message and "holonomic" in message


# ---------------------------------------------------------------- the service survives them


@pytest.fixture(scope="module")
def svc():
    port = free_port()
    p = service(port, "--workers", "1").wait_ready()
    client = PlannerClient(connect=[endpoint(port)], timeout=20)
    client.wait_for_service()
    yield client, port
    client.close()
    assert p.stop() == 0


def upload_error(port: int, name: str, body: bytes) -> dict:
    oks, errs = raw_get(port, f"planner/maps/{name}", body)
    assert oks == [] and len(errs) == 1, (oks, errs)
    return errs[0]["error"]


@pytest.mark.parametrize("body", [
    json.dumps({"yaml": GOOD_YAML, "image": base64.b64encode(b"P2\n100000 100000\n255\n0\n").decode()}).encode(),
    json.dumps({"occupancy_grid": grid(10000, 10000, data=[])}).encode(),
    b'{"occupancy_grid": {"width": 2, "height": 1, "resolution": 0.05, "origin": [0, 0, 0], "data": [0, 1e400]}}',
    json.dumps({"occupancy_grid": grid(data=[0] * 11 + ["5"])}).encode(),
])
def test_hostile_uploads_are_invalid_maps_and_the_service_serves_on(svc, body):
    client, port = svc
    assert upload_error(port, "hostile", body)["code"] == "invalid_map"
    assert "hostile" not in {m.name for m in client.maps()}
    assert client.plan(**{**CLASSIC, "planner": "rrt"}).status == "exact"


@pytest.mark.parametrize("far", [1e6, 1e8, 1e300])
def test_validate_with_a_waypoint_far_outside_the_map_answers_at_once(svc, far):
    client, port = svc
    oks, errs = raw_get(port, "planner/validate",
                        json.dumps({"map": "turtlebot3_world", "path": [[-1.5, -1.5], [far, -1.5]]}).encode())
    assert errs == [] and oks == [{"map": "turtlebot3_world", "valid": False, "first_invalid": 1}]


def test_validate_finds_a_collision_before_the_first_bad_waypoint(svc):
    _, port = svc
    path = [[-1.5, -1.5], [1.5, 1.5], [-1.5, -1.5], [1e6, 0]]  # the diagonal hits a pillar at once
    oks, _ = raw_get(port, "planner/validate", json.dumps({"map": "turtlebot3_world", "path": path}).encode())
    assert oks[0]["first_invalid"] == 1


def test_validate_refuses_more_waypoints_than_its_limit(svc):
    _, port = svc
    path = [[-1.5, -1.5], [-1.5, -1.45]] * (MAX_VALIDATE_WAYPOINTS // 2 + 1)
    oks, errs = raw_get(port, "planner/validate", json.dumps({"map": "turtlebot3_world", "path": path}).encode())
    assert oks == [] and errs[0]["error"]["code"] == "invalid_request"
    assert str(MAX_VALIDATE_WAYPOINTS) in errs[0]["error"]["message"]


def test_a_walk_past_the_check_limit_is_refused_but_an_early_collision_is_answered(tb3):
    field = tb3.clearance()
    clear = np.array([[-1.5, -1.5], [-1.5, -1.0]] * 50)  # 99 clear stretches of 20 points
    assert first_invalid_waypoint(field, clear, 0.05, 0.025, max_checks=10_000) is None
    with pytest.raises(PlanningError, match="more than the 1000 points"):
        first_invalid_waypoint(field, clear, 0.05, 0.025, max_checks=1000)
    hits_at_once = np.concatenate([[[-1.5, -1.5], [1.5, 1.5]], clear])
    assert first_invalid_waypoint(field, hits_at_once, 0.05, 0.025, max_checks=1000) == 1


def test_a_plan_nested_200000_deep_is_an_invalid_request_over_zenoh(svc):
    client, port = svc
    payload = b'{"map": "turtlebot3_world", "start": ' + b"[" * 200_000 + b"]" * 200_000 + b"}"
    oks, errs = raw_get(port, "planner/plan", payload)
    assert oks == [] and errs[0]["error"]["code"] == "invalid_request"
    assert client.health().status == "ok"


def test_advertised_planner_refusals_reach_a_zenoh_client(svc):
    client, _ = svc
    with pytest.raises(PlannerError) as info:
        client.plan(**{**CLASSIC, "planner": "AORRTC", "motion": "dubins"})
    assert info.value.code == "unknown_planner"


def test_the_client_library_refuses_an_upload_larger_than_a_service_takes(svc):
    client, _ = svc
    huge = {"width": 1, "height": 1, "resolution": 0.05, "origin": [0, 0, 0], "data": [0],
            "pad": "x" * MAX_UPLOAD_BYTES}
    with pytest.raises(PlanningError, match="larger than the") as info:
        client.upload_map("huge", occupancy_grid=huge)
    assert info.value.code is ErrorCode.INVALID_MAP


def test_a_query_past_the_transport_limit_is_dropped_and_the_service_serves_on(svc):
    client, port = svc
    with zenoh.open(make_config(mode="client", connect=[endpoint(port)])) as session:
        replies = list(session.get("planner/maps/huge", payload=b"x" * (MAX_UPLOAD_BYTES + 2 * 1024 * 1024),
                                   timeout=3.0))
    # No reply from the service (zenoh dropped the message unread); only the local timeout.
    assert [r.err.payload.to_bytes() for r in replies if r.err is not None] == [b"Timeout"]
    assert all(r.ok is None for r in replies)
    assert client.plan(**{**CLASSIC, "planner": "rrt"}).status == "exact"
    assert "huge" not in {m.name for m in client.maps()}
