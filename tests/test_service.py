"""The service over zenoh, as a real process on 127.0.0.1, asked by the real client library."""

from __future__ import annotations

import base64
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import zenoh

from planner_service.planning.maps import load_map, occupancy_grid
from planner_service.service.client import PlannerClient, PlannerError
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import (
    Process,
    Processes,
    endpoint,
    free_port,
    router_and_instances,
    service,
    wait_until,
)
from tests.conftest import CLASSIC, MAPS, TB3_YAML, sealed_room_pixels, write_map
from tests.exact_geometry import check_path

# Its module-scoped fixtures start processes: the whole module runs on one pytest-xdist worker.
pytestmark = pytest.mark.xdist_group("test_service")

SLOW = {"planner": "rrtstar", "converge": False}  # a plan that takes its whole time limit
RRT = {**CLASSIC, "planner": "rrt"}


@pytest.fixture(scope="module")
def svc():
    port = free_port()
    with Processes() as group:
        p = group.add(service(port, "--workers", "2", "--queue", "8"))
        with PlannerClient(connect=[endpoint(port)], timeout=20) as client:
            client.wait_for_service()
            yield p, client, port
        assert group.stop(p) == 0


def raw_get(port: int, key: str, payload: bytes | None = None, timeout: float = 10.0):
    """A generic zenoh query, as a third-party client would send it: (oks, errors)."""
    with zenoh.open(make_config(mode="client", connect=[endpoint(port)])) as session:
        oks, errs = [], []
        for reply in session.get(key, payload=payload, timeout=timeout):
            if reply.ok is not None:
                oks.append(json.loads(reply.ok.payload.to_bytes()))
            else:
                errs.append(json.loads(reply.err.payload.to_bytes()))
        return oks, errs


def test_plan_over_zenoh_is_a_valid_path(svc):
    _, client, _ = svc
    reply = client.plan(**{k: v for k, v in RRT.items()}, motion="dubins", waypoint_spacing=0.02)
    assert reply.status == "exact" and reply.planner == "RRT" and reply.path.shape[1] == 3
    check_path(reply.wire(), {**RRT, "motion": "dubins", "waypoint_spacing": 0.02}, TB3_YAML)


def test_a_generic_zenoh_client_gets_exactly_one_reply(svc):
    _, _, port = svc
    oks, errs = raw_get(port, "planner/plan", json.dumps(RRT).encode())
    assert len(oks) == 1 and not errs and oks[0]["status"] == "exact"
    oks, errs = raw_get(port, "planner/plan", b"{broken")
    assert not oks and errs[0]["error"]["code"] == "invalid_request"


def test_maps_map_info_and_health(svc):
    _, client, _ = svc
    names = [m.name for m in client.maps()]
    assert "turtlebot3_world" in names and "door" in names
    info = client.map_info("turtlebot3_world")
    assert info.width == 384 and info.bounds == pytest.approx([-10, -10, 9.2, 9.2])
    assert set(info.wire()) >= {"name", "width", "height", "resolution", "origin", "bounds", "free_fraction"}
    health = client.health()
    assert health.status == "ok" and health.workers == 2 and health.maps == len(names)
    assert {"busy", "version"} <= set(health.wire())
    with pytest.raises(PlannerError) as info:
        client.map_info("nowhere")
    assert info.value.code == "unknown_map"


@pytest.mark.parametrize("payload, code", [
    (b"not json at all", "invalid_request"),
    (b'{"map": "turtlebot3_world", "start": [NaN, 0, 0], "goal": [1, 1]}', "invalid_request"),
    (json.dumps({"map": "turtlebot3_world", "goal": [1, 1]}).encode(), "invalid_request"),
    (json.dumps({**RRT, "time_limit": "soon"}).encode(), "invalid_request"),
    (json.dumps({**RRT, "map": "atlantis"}).encode(), "unknown_map"),
    (json.dumps({**RRT, "planner": "dijkstra"}).encode(), "unknown_planner"),
    (json.dumps({**RRT, "motion": "hovercraft"}).encode(), "unknown_planner"),
    (json.dumps({**RRT, "start": [0.0, 0.0, 0.0]}).encode(), "start_invalid"),
    (json.dumps({**RRT, "goal": [40.0, 0.0]}).encode(), "goal_invalid"),
    (b'{"map": "' + b"x" * 5_000_000 + b'"}', "invalid_request"),
])
def test_every_bad_request_gets_its_error_code_and_the_service_stays_healthy(svc, payload, code):
    _, client, port = svc
    oks, errs = raw_get(port, "planner/plan", payload)
    assert not oks and len(errs) == 1
    assert errs[0]["error"]["code"] == code and errs[0]["error"]["message"]
    assert client.health().status == "ok"
    assert client.plan(**RRT, motion="holonomic").status == "exact"


def test_a_sealed_goal_gives_no_solution(svc, tmp_path):
    _, client, _ = svc
    import cv2

    ok, png = cv2.imencode(".png", sealed_room_pixels())
    client.upload_map("sealed", yaml_text="image: x.png\nresolution: 0.05\norigin: [0, 0, 0]\n", image=png.tobytes())
    t0 = time.monotonic()
    with pytest.raises(PlannerError) as info:
        client.plan("sealed", start=(0.5, 1.0, 0.0), goal=(2.25, 1.0), planner="rrt", time_limit=0.5)
    assert info.value.code == "no_solution" and time.monotonic() - t0 < 5


def test_bad_uploads_are_invalid_map_and_change_nothing(svc):
    _, client, port = svc
    before = client.map_info("door")
    corrupt = {"yaml": "image: door.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n",
               "image": base64.b64encode(b"P5\n120 60\n255\n" + b"\x00" * 100).decode()}
    for body in (corrupt, {"yaml": "image: a.pgm\n", "image": "!!!not base64"}, {"something": "else"},
                 {"occupancy_grid": {"width": 2, "height": 2, "resolution": 0.1, "origin": [0, 0, 0], "data": [0]}}):
        oks, errs = raw_get(port, "planner/maps/door", json.dumps(body).encode())
        assert not oks and errs[0]["error"]["code"] == "invalid_map", errs
    oks, errs = raw_get(port, "planner/maps/door", b"{nope")
    assert errs[0]["error"]["code"] == "invalid_map"
    assert client.map_info("door") == before
    assert client.plan("door", start=(1.0, 1.5, 0.0), goal=(5.0, 1.5), planner="rrt").status == "exact"


def test_upload_then_plan_on_it(svc):
    _, client, _ = svc
    info = client.upload_map("uploaded_door", MAPS / "door.yaml")
    assert info.name == "uploaded_door" and info.width == 120
    reply = client.plan("uploaded_door", start=(1.0, 1.5, 0.0), goal=(5.0, 1.5), planner="rrt", motion="holonomic")
    assert reply.status == "exact" and reply.map == "uploaded_door"
    # An OccupancyGrid replaces it: the same room with the door shut.
    client.upload_map("uploaded_door", occupancy_grid=shut_door_grid())
    with pytest.raises(PlannerError) as info:
        client.plan("uploaded_door", start=(1.0, 1.5, 0.0), goal=(5.0, 1.5), planner="rrt", time_limit=0.3)
    assert info.value.code == "no_solution"


def plan_concurrently(client, seeds, **fields) -> tuple[list, list]:
    """One fresh client per seed, each in a thread, all at once, on ``client``'s session: (replies,
    errors). Each plans at once, before its liveliness subscriber has heard the instances' tokens:
    the client must ask for them itself, or its plan goes to the generic key, which zenoh gives to
    one instance (3 of 20 fresh clients did so on a calm machine)."""
    replies, errors = [], []

    def one(seed):
        with PlannerClient(session=client.session, prefix=client.prefix, timeout=client.timeout) as own:
            try:
                replies.append(own.plan(**{**RRT, **fields}, seed=seed))
            except PlannerError as e:
                errors.append(e)

    threads = [threading.Thread(target=one, args=(seed,)) for seed in seeds]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    return replies, errors


def test_eight_concurrent_requests_are_all_answered(svc):
    _, client, _ = svc
    replies, errors = plan_concurrently(client, range(8), motion="dubins")
    assert not errors and len(replies) == 8
    for r in replies:
        check_path(r.wire(), {**RRT, "motion": "dubins"}, TB3_YAML)


def test_seeded_requests_are_reproducible_in_the_service(svc):
    _, client, _ = svc
    a = client.plan(**RRT, motion="reeds_shepp", seed=11)
    b = client.plan(**RRT, motion="reeds_shepp", seed=11)
    c = client.plan(**RRT, motion="reeds_shepp", seed=12)
    assert np.array_equal(a.path, b.path) and not np.array_equal(a.path, c.path)


def test_busy_when_every_worker_and_the_queue_are_taken(processes):
    port = free_port()
    p = processes.add(service(port, "--workers", "1", "--queue", "0"))
    with PlannerClient(connect=[endpoint(port)], timeout=20) as client:
        client.wait_for_service()
        slow = threading.Thread(target=lambda: client.plan(**CLASSIC, **SLOW, time_limit=2.0))
        slow.start()
        wait_until(lambda: client.health().busy == 1, what="the worker to be busy")
        with pytest.raises(PlannerError) as info:
            client.plan(**RRT)
        assert info.value.code == "busy"
        slow.join(30)
        assert client.plan(**RRT).status == "exact"
    assert processes.stop(p) == 0


def test_two_instances_behind_a_router_answer_each_request_once_and_share_the_load(tb3):
    with Processes() as group:
        connect, instances = router_and_instances(group, 2, "--workers", "1")
        with PlannerClient(connect=[connect], timeout=20) as client:
            ids = client.wait_for_service(count=2)
            replies, errors = [], []
            for batch in range(5):
                done, failed = plan_concurrently(client, range(batch * 4, batch * 4 + 4), motion="holonomic")
                replies += done
                errors += failed
            assert not errors and len(replies) == 20
            assert all(r.instance in ids for r in replies), "each fresh client picked an instance, none the generic key"
            served = {i: client.health(i).served for i in ids}
            assert sum(served.values()) == 20, "each request answered exactly once"
            assert min(served.values()) >= 4, f"both instances share the work: {served}"
            # One instance dies: the other carries on.
            instances[0].proc.kill()
            instances[0].proc.wait()
            wait_until(lambda: len(client.instances()) == 1, what="the dead instance's token to go")
            assert client.plan(**RRT).status == "exact"


def test_the_generic_key_still_works_with_two_peer_instances(processes):
    ports = [free_port(), free_port()]
    processes.add(service(ports[0], "--workers", "1"))
    processes.start("serve", "--listen", endpoint(ports[1]), "--connect", endpoint(ports[0]), "--workers", "1")
    with PlannerClient(connect=[endpoint(ports[0])], timeout=20) as client:
        client.wait_for_service(count=2)
    oks, errs = raw_get(ports[0], "planner/plan", json.dumps(RRT).encode())
    assert len(oks) == 1 and not errs


def test_cli_query_prints_the_reply(svc):
    import subprocess
    import sys

    _, _, port = svc
    out = subprocess.run([sys.executable, "-m", "planner_service", "query", "--connect", endpoint(port), "plan",
                          "--map", "turtlebot3_world", "--start", "-1.5", "-1.5", "0", "--goal", "1.5", "1.5",
                          "--planner", "rrt"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    reply = json.loads(out.stdout)
    assert reply["status"] == "exact" and math.isclose(reply["path"][0][0], -1.5)
    out = subprocess.run([sys.executable, "-m", "planner_service", "query", "--connect", endpoint(port), "plan",
                          "--map", "turtlebot3_world", "--start", "0", "0", "0", "--goal", "1.5", "1.5"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and json.loads(out.stdout)["error"]["code"] == "start_invalid"


def test_a_client_timeout_is_its_own_error(svc):
    from planner_service.service.client import PlannerTimeout

    _, _, port = svc
    with PlannerClient(connect=[endpoint(port)], timeout=0.3) as impatient:
        impatient.wait_for_service()
        with pytest.raises(PlannerTimeout) as info:
            impatient.plan(**CLASSIC, **SLOW, time_limit=1.5)
    assert info.value.code == "timeout"


def test_a_request_fails_over_when_its_instance_dies_mid_request():
    with Processes() as group:
        connect, instances = router_and_instances(group, 2, "--workers", "1")
        by_id = {inst.output().split("instance ")[1].split(",")[0]: inst for inst in instances}
        with PlannerClient(connect=[connect], timeout=30) as client:
            client.wait_for_service(count=2)
            result = {}
            t = threading.Thread(target=lambda: result.update(
                reply=client.plan(**CLASSIC, **SLOW, motion="holonomic", time_limit=1.5)))
            t.start()
            busy = wait_until(lambda: [i for i in by_id if client.health(i).busy], what="a busy instance")[0]
            by_id[busy].proc.kill()
            t.join(30)
            assert result["reply"].status == "exact"
            assert result["reply"].instance != busy


def test_validate_says_whether_a_path_is_still_clear(svc):
    _, client, port = svc
    reply = client.plan(**RRT, motion="holonomic", waypoint_spacing=0.05)
    assert client.validate("turtlebot3_world", reply.path, 0.0525).wire() == {
        "map": "turtlebot3_world", "valid": True, "first_invalid": None}
    through_a_pillar = [[-1.5, 0.0, 0.0], [0.0, 0.0, 0.0], [1.5, 0.0, 0.0]]
    answer = client.validate("turtlebot3_world", through_a_pillar, 0.0525)
    assert answer.valid is False and answer.first_invalid == 1
    for body in ({"map": "turtlebot3_world"}, {"map": "turtlebot3_world", "path": [[0, "x"]]},
                 {"map": "turtlebot3_world", "path": [[0.0, 0.0]], "robot_radius": -1}):
        oks, errs = raw_get(port, "planner/validate", json.dumps(body).encode())
        assert errs[0]["error"]["code"] == "invalid_request"
    oks, errs = raw_get(port, "planner/validate", json.dumps({"map": "nowhere", "path": [[0, 0]]}).encode())
    assert errs[0]["error"]["code"] == "unknown_map"


def shut_door_grid() -> dict:
    door = load_map(MAPS / "door.yaml")
    occupancy = door.occupancy.copy()
    occupancy[:, 59:62] = 100
    return occupancy_grid(occupancy, door.resolution, door.origin)


def moved_door_map(folder) -> Path:
    """door.yaml with its door (y 1.35 .. 1.65 m) walled up and a new one at y 2.4 .. 2.7 m."""
    img = cv2.imread(str(MAPS / "door.pgm"), cv2.IMREAD_UNCHANGED)
    img[27:33, 59:62] = 0
    img[6:12, 59:62] = 254
    return write_map(folder, "moved_door", img)


def door_crossing(reply) -> float:
    path = np.asarray(reply.path)
    return float(path[np.argmin(np.abs(path[:, 0] - 3.0)), 1])


def test_a_plan_running_during_an_upload_is_valid_on_the_map_it_started_on(svc, tmp_path):
    _, client, _ = svc
    client.upload_map("atomic_door", MAPS / "door.yaml")
    moved = moved_door_map(tmp_path)
    request = {"start": [1.0, 1.5, 0.0], "goal": [5.0, 1.5], **SLOW, "motion": "holonomic"}
    result = {}
    t = threading.Thread(target=lambda: result.update(reply=client.plan("atomic_door", **request, time_limit=1.5)))
    t.start()
    wait_until(lambda: client.health().busy >= 1, what="the plan to be running")
    client.upload_map("atomic_door", moved)
    t.join(30)
    check_path(result["reply"].wire(), request, MAPS / "door.yaml")
    assert 1.35 < door_crossing(result["reply"]) < 1.65, "through the door of the map it started on"
    after = client.plan("atomic_door", **{**request, "planner": "rrt"}, time_limit=1.0)
    check_path(after.wire(), request, moved)
    assert 2.4 < door_crossing(after) < 2.7, "the next plan uses the new map's door"
    with pytest.raises(AssertionError):  # so the judge would have caught a plan made on the wrong map
        check_path(after.wire(), request, MAPS / "door.yaml")


def answers_to_one_query(port: int, payload: dict, during, timeout: float = 30.0):
    """Send one plan query with a plain zenoh get, do ``during()`` while it runs, and return
    every reply the query received (a correct service sends exactly one)."""
    result = {}
    t = threading.Thread(target=lambda: result.update(replies=raw_get(port, "planner/plan",
                                                                      json.dumps(payload).encode(), timeout)))
    t.start()
    during()
    t.join(timeout + 5)
    return result["replies"]


def busy_worker(client) -> int:
    wait_until(lambda: client.health().busy == 1, what="the worker to be busy")
    return client.health().worker_pids[0]


@pytest.mark.parametrize("signum, time_limit, words", [
    (signal.SIGKILL, 10.0, "died"),  # a crash
    (signal.SIGSTOP, 0.5, "overran its deadline"),  # a stopped process is the surest overrun
])
def test_a_lost_worker_answers_its_query_once_with_internal_and_is_replaced(processes, signum, time_limit, words):
    port = free_port()
    processes.add(service(port, "--workers", "1"))
    with PlannerClient(connect=[endpoint(port)], timeout=30) as client:
        client.wait_for_service()
        pids = []

        def hit_the_worker():
            pids.append(busy_worker(client))
            os.kill(pids[0], signum)

        oks, errs = answers_to_one_query(port, {**CLASSIC, **SLOW, "time_limit": time_limit},
                                         hit_the_worker)
        assert oks == [] and len(errs) == 1
        assert errs[0]["error"]["code"] == "internal" and words in errs[0]["error"]["message"]
        assert client.health().worker_pids[0] != pids[0]
        assert client.plan(**RRT).status == "exact"


def test_sigterm_answers_the_query_in_flight_once(processes):
    port = free_port()
    p = processes.add(service(port, "--workers", "1"))
    with PlannerClient(connect=[endpoint(port)], timeout=20) as client:
        client.wait_for_service()

        def stop_the_service():
            busy_worker(client)
            p.proc.send_signal(signal.SIGTERM)

        oks, errs = answers_to_one_query(port, {**CLASSIC, **SLOW, "time_limit": 20.0}, stop_the_service)
    assert oks == [] and len(errs) == 1
    assert errs[0]["error"]["code"] == "internal" and "shutting down" in errs[0]["error"]["message"]
    assert p.proc.wait(10) == 0 and "stopped" in p.output()


STOP_SIGNAL_ON_ANOTHER_THREAD = """
import linecache, signal, sys, threading, time
from planner_service.service.daemon import StopSignals

signals = StopSignals()
main = threading.main_thread().ident

def main_at_its_blocking_call():
    frame = sys._current_frames()[main]
    line = linecache.getline(frame.f_code.co_filename, frame.f_lineno)
    return ".acquire()" in line or ".recv(" in line

def stop_from_this_thread():
    seen = 0
    while seen < 100:  # there many times over, each after a GIL release: blocked in it, not on the way in
        seen = seen + 1 if main_at_its_blocking_call() else 0
        time.sleep(0)
    signal.pthread_kill(threading.get_ident(), signal.SIGTERM)

threading.Thread(target=stop_from_this_thread).start()
print(signals.wait())
"""


def test_a_stop_signal_the_kernel_hands_to_another_thread_still_stops_the_program():
    """The kernel gives a process's signal to any of its threads (zenoh's among them). A main
    thread blocked on a lock never ran the handler: 3 of 320 stops under load never ended."""
    out = subprocess.run([sys.executable, "-c", STOP_SIGNAL_ON_ANOTHER_THREAD], capture_output=True, text=True,
                         timeout=20)
    assert (out.returncode, out.stdout.strip()) == (0, "SIGTERM"), out.stderr


def test_cli_query_uploads_and_reads_maps(svc, tmp_path):
    import subprocess
    import sys

    _, _, port = svc

    def query(*args):
        out = subprocess.run([sys.executable, "-m", "planner_service", "query", "--connect", endpoint(port), *args],
                             capture_output=True, text=True, timeout=60)
        return out.returncode, json.loads(out.stdout)

    code, info = query("upload", "--name", "cli_door", "--yaml", str(MAPS / "door.yaml"))
    assert code == 0 and info["name"] == "cli_door" and info["width"] == 120
    grid = tmp_path / "grid.json"
    grid.write_text(json.dumps(shut_door_grid()))
    code, info = query("upload", "--name", "cli_grid", "--grid", str(grid))
    assert code == 0 and info["name"] == "cli_grid"
    code, info = query("map", "cli_door")
    assert code == 0 and info["height"] == 60
    code, body = query("maps")
    assert {"cli_door", "cli_grid"} <= {m["name"] for m in body["maps"]}
    code, body = query("health")
    assert code == 0 and body["status"] == "ok"


def test_a_killed_service_leaves_nothing_that_the_next_start_does_not_remove(processes, short_tmp):
    tmp_path = short_tmp
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    live = processes.add(Process("serve", "--listen", endpoint(free_port()), "--workers", "1", env=env))
    doomed = processes.add(Process("serve", "--listen", endpoint(free_port()), "--workers", "1", env=env))
    folders = {p.name for p in tmp_path.iterdir()}
    assert len(folders) == 2
    doomed.proc.kill()
    doomed.proc.wait()  # its maps were memory files: the kernel has freed them with the process
    assert not any(name.startswith(f"planner-service-{doomed.proc.pid}-") for name in os.listdir("/dev/shm"))
    processes.add(Process("serve", "--listen", endpoint(free_port()), "--workers", "1", env=env))
    after = {p.name for p in tmp_path.iterdir()}
    assert not any(f"-{doomed.proc.pid}-" in name for name in after), "the dead one's folder is swept"
    assert any(f"-{live.proc.pid}-" in name for name in after), "a live instance's folder is never touched"


def test_a_lone_client_may_use_every_place_of_an_idle_service(svc):
    """Eight requests at once from one unnamed client, on 2 workers with a queue of 8: all planned."""
    _, _, port = svc
    replies, done = [], threading.Semaphore(0)

    def on_reply(reply):
        replies.append("ok" if reply.ok is not None else json.loads(reply.err.payload.to_bytes())["error"]["code"])

    with zenoh.open(make_config(mode="client", connect=[endpoint(port)])) as session:
        payload = json.dumps({**CLASSIC, **SLOW, "time_limit": 0.3}).encode()
        for _ in range(8):  # no attachment: the anonymous client
            session.get("planner/plan", zenoh.handlers.Callback(on_reply, done.release), payload=payload, timeout=30)
        for _ in range(8):
            assert done.acquire(timeout=40)
    assert replies == ["ok"] * 8


def test_a_flooding_client_loses_places_to_another_which_is_served_in_turn(processes):
    """1 worker + 3 queued places. A flood of 6 fills them (2 busy); another client's request then
    takes the flood's newest queued place, and is dispatched in turn with the flood's, not after it."""
    port = free_port()
    processes.add(service(port, "--workers", "1", "--queue", "3"))
    finished, lock = [], threading.Lock()
    with PlannerClient(connect=[endpoint(port)], timeout=30, name="flood") as flood, \
            PlannerClient(connect=[endpoint(port)], timeout=30, name="polite") as polite:
        flood.wait_for_service()

        def ask(client, n, **fields):
            try:
                outcome = client.plan(**{**CLASSIC, **SLOW, "time_limit": 1.5, **fields}).status
            except PlannerError as e:
                outcome = e.code.value
            with lock:
                finished.append((client.name, n, outcome))

        floods = [threading.Thread(target=ask, args=(flood, n)) for n in range(6)]
        for t in floods:
            t.start()
        wait_until(lambda: sum(1 for f in finished if f[2] == "busy") == 2, what="the flood's surplus refused")
        assert polite.health().busy + polite.health().queued == 4
        ask(polite, 0, planner="rrt")
        for t in floods:
            t.join(30)
    outcomes = [(name, outcome) for name, _, outcome in finished]
    assert ("polite", "exact") in outcomes
    assert outcomes.count(("flood", "busy")) == 3, "the flood's newest queued request gave its place up"
    assert outcomes.count(("flood", "exact")) == 3
    planned = [name for name, outcome in outcomes if outcome == "exact"]
    assert planned.index("polite") < len(planned) - 1, "the other client was not served after the whole flood"


def test_uploads_of_one_map_past_the_rate_are_busy_and_others_go_on(svc):
    _, client, _ = svc
    grid = shut_door_grid()
    codes = []
    for _ in range(8):  # back to back: well within a second
        try:
            client.upload_map("rate_limited", occupancy_grid=grid)
            codes.append("ok")
        except PlannerError as e:
            codes.append(e.code)
    assert codes.count("ok") <= 5 and "busy" in codes
    client.upload_map("another_map", occupancy_grid=grid)
