"""One map on every instance: uploads replicated to every live instance and to late joiners, the
newest version winning everywhere, kept across restarts by ``serve --store``, never half-applied.
Real service processes behind a real router on 127.0.0.1."""

from __future__ import annotations

import json
import signal
import threading
from pathlib import Path

import numpy as np
import pytest
import zenoh

from planner_service.planning.maps import load_map, map_from_occupancy_grid, occupancy_grid
from planner_service.protocol.errors import PlanningError
from planner_service.protocol.replies import version_order
from planner_service.service.client import PlannerClient, PlannerError
from planner_service.service.map_replication import decode_replica, encode_replica
from planner_service.service.zenoh_config import make_config
from planner_service.tools.processes import Process, endpoint, free_port, wait_until
from tests.conftest import MAPS
from tests.exact_geometry import check_path

DOOR_PLAN = {"start": [1.0, 1.5, 0.0], "goal": [5.0, 1.5], "planner": "rrt", "motion": "holonomic"}


def door_grid(box_at: int | None = None) -> dict:
    """The door map as an OccupancyGrid; ``box_at``: a column index with a small box in the open
    room (another map, its own hash, still passable)."""
    door = load_map(MAPS / "door.yaml")
    occupancy = door.occupancy.copy()
    if box_at is not None:
        occupancy[10:14, box_at:box_at + 3] = 100
    return occupancy_grid(occupancy, door.resolution, door.origin)


def grid_hash(grid: dict) -> str:
    return map_from_occupancy_grid(grid, "x").grid_hash()


def serve(connect: str, *extra: str) -> Process:
    return Process("serve", "--mode", "client", "--connect", connect, "--workers", "1", *extra)


@pytest.fixture
def network(processes):
    connect = endpoint(free_port())
    processes.start("router", "--listen", connect)
    return connect


def start_instances(processes, connect: str, count: int, *extra: str) -> list[Process]:
    started = [serve(connect, *extra) for _ in range(count)]
    for p in started:
        processes.add(p)
    return started


def instance_id(process: Process) -> str:
    line = next(line for line in process.lines if "planner-service ready" in line)
    return line.split("instance ", 1)[1].split(",", 1)[0]


def plan_on(session: zenoh.Session, instance: str, map_name: str) -> dict:
    """A plan asked of one instance directly: the reply, or the error object."""
    body = json.dumps({"map": map_name, **DOOR_PLAN}).encode()
    for reply in session.get(f"planner/instances/{instance}/plan", payload=body, timeout=20):
        return json.loads((reply.ok or reply.err).payload.to_bytes())
    raise AssertionError(f"instance {instance} did not answer")


def versions(client: PlannerClient, ids: list[str], name: str) -> list[tuple[str | None, str | None]]:
    out = []
    for i in ids:
        try:
            info = client.map_info(name, i)
            out.append((info.version, info.hash))
        except PlannerError:
            out.append((None, None))
    return out


def test_an_upload_reaches_every_instance_which_plans_on_it_from_the_first_plan(processes, network):
    """The issue's case: before, an upload reached one of two instances and 10 of 12 plans failed."""
    ids = [instance_id(p) for p in start_instances(processes, network, 3)]
    with PlannerClient(connect=[network], timeout=20) as client:
        client.wait_for_service(3)
        info = client.upload_map("shared_door", occupancy_grid=door_grid())
        assert info.version is not None and info.hash == grid_hash(door_grid())
        assert set(versions(client, ids, "shared_door")) == {(info.version, info.hash)}
        with zenoh.open(make_config(mode="client", connect=[network])) as session:
            for i in ids:  # the first plan on each instance
                reply = plan_on(session, i, "shared_door")
                assert reply.get("status") == "exact", reply
                check_path(reply, DOOR_PLAN, MAPS / "door.yaml")
        outcomes = [client.plan("shared_door", DOOR_PLAN["start"], DOOR_PLAN["goal"], planner="rrt").status
                    for _ in range(12)]
        assert outcomes == ["exact"] * 12
        assert {m.name: m.version for m in client.maps()}["shared_door"] == info.version


def test_a_late_joiner_has_every_current_map_before_it_is_ready(processes, network):
    start_instances(processes, network, 1)
    with PlannerClient(connect=[network], timeout=20) as client:
        client.wait_for_service()
        first = client.upload_map("early", occupancy_grid=door_grid())
        second = client.upload_map("early_boxed", occupancy_grid=door_grid(box_at=40))
        late = processes.add(serve(network))
        late_id = instance_id(late)
        client.wait_for_service(2)  # its token, declared after its queryables: they are routed too
        assert client.map_info("early", late_id).version == first.version
        assert client.map_info("early_boxed", late_id).hash == second.hash
        with zenoh.open(make_config(mode="client", connect=[network])) as session:
            assert plan_on(session, late_id, "early_boxed").get("status") == "exact"


def test_two_uploads_of_one_name_at_once_leave_every_instance_with_the_same_map(processes, network):
    ids = [instance_id(p) for p in start_instances(processes, network, 3)]
    grids = [door_grid(box_at=30), door_grid(box_at=60)]
    with PlannerClient(connect=[network], timeout=20, name="a") as a, \
            PlannerClient(connect=[network], timeout=20, name="b") as b:
        a.wait_for_service(3)
        b.wait_for_service(3)
        for _ in range(3):  # three rounds: each time both at once, through two different instances
            threads = [threading.Thread(target=c.upload_map, args=("contested",),
                                        kwargs={"occupancy_grid": g, "instance": i, "wait": None})
                       for c, g, i in zip((a, b), grids, ids[:2])]
            for t in threads:
                t.start()
            for t in threads:
                t.join(30)
            agreed = wait_until(lambda: len(set(versions(a, ids, "contested"))) == 1 and
                                versions(a, ids, "contested")[0], 10, "the instances to agree")
            version, hash_ = agreed
            assert hash_ in {grid_hash(g) for g in grids}
            assert version is not None


def test_a_store_brings_the_map_back_identical_after_every_instance_is_killed(processes, network, tmp_path):
    stores = [tmp_path / "a", tmp_path / "b"]
    started = [processes.add(serve(network, "--store", str(s))) for s in stores]
    with PlannerClient(connect=[network], timeout=20) as client:
        client.wait_for_service(2)
        info = client.upload_map("kept", occupancy_grid=door_grid(box_at=50))
    for p in started:
        p.proc.send_signal(signal.SIGKILL)
        processes.stop(p)
    restarted = [processes.add(serve(network, "--store", str(s))) for s in stores]
    with PlannerClient(connect=[network], timeout=20) as client:
        client.wait_for_service(2)
        for p in restarted:
            back = client.map_info("kept", instance_id(p))
            assert (back.version, back.hash) == (info.version, info.hash)
            assert "1 from the store" in p.output()
    for store in stores:
        assert sorted(f.suffix for f in store.iterdir()) == [".pgm", ".yaml"], "one map, no half file"
        assert load_map(store / "kept.yaml").grid_hash() == info.hash  # map_server's format, read back


def test_a_kill_during_uploads_leaves_the_old_map_or_a_new_one_and_no_half_file(processes, network, tmp_path):
    """Uploads of different maps to one name, back to back, through an instance with a store,
    which is SIGKILLed mid-stream: the other instance has one of them, whole; the killed one comes
    back from its store with one of them, whole, and the store holds no half-written file."""
    store = tmp_path / "store"
    doomed, survivor = (processes.add(serve(network, *extra)) for extra in (["--store", str(store)], []))
    doomed_id, survivor_id = instance_id(doomed), instance_id(survivor)
    grids = [door_grid(box_at=column) for column in (20, 35, 50, 65, 80)]
    hashes = {grid_hash(g) for g in grids}
    done, accepted = threading.Event(), []
    with PlannerClient(connect=[network], timeout=10) as client:
        client.wait_for_service(2)
        client.upload_map("churn", occupancy_grid=grids[0], instance=doomed_id)

        def churn():
            n = 0
            while not done.is_set():
                n += 1
                try:
                    client.upload_map("churn", occupancy_grid=grids[n % len(grids)], instance=doomed_id, wait=None)
                    accepted.append(n)
                except PlanningError:  # the rate limit, or the instance gone
                    pass

        thread = threading.Thread(target=churn)
        thread.start()
        try:
            wait_until(lambda: len(accepted) >= 3, 10, "uploads under way")
            doomed.proc.send_signal(signal.SIGKILL)
            processes.stop(doomed)
        finally:
            done.set()
            thread.join(30)
        assert client.map_info("churn", survivor_id).hash in hashes
    back = processes.add(serve(network, "--store", str(store)))
    with PlannerClient(connect=[network], timeout=10) as client:
        client.wait_for_service(2)
        assert client.map_info("churn", instance_id(back)).hash in hashes
    assert not list(store.glob("*.tmp")) and len(list(store.glob("*.pgm"))) == 1


def test_what_a_crash_leaves_in_a_store_is_removed_with_a_warning_and_a_bad_map_not_loaded(processes, network,
                                                                                          tmp_path):
    store = tmp_path / "store"
    first = processes.add(serve(network, "--store", str(store)))
    with PlannerClient(connect=[network], timeout=10) as client:
        client.wait_for_service()
        client.upload_map("good", occupancy_grid=door_grid())
        client.upload_map("tampered", occupancy_grid=door_grid(box_at=40))
    processes.stop(first)
    (store / "half.yaml.tmp").write_text("image: half")  # a save cut short, at each step
    (store / "orphan.0123456789ab.pgm").write_bytes(b"P5\n1 1\n255\n\x00")
    tampered = next(store.glob("tampered.*.pgm"))
    pixels = tampered.read_bytes()
    tampered.write_bytes(pixels[:-1] + bytes([0 if pixels[-1] else 254]))  # one cell changed: not its hash
    again = processes.add(serve(network, "--store", str(store)))
    out = again.output()
    assert "half.yaml.tmp, half-written" in out and "orphan.0123456789ab.pgm, an image no map names" in out
    assert "tampered.yaml not loaded: its image does not match its hash" in out
    with PlannerClient(connect=[network], timeout=10) as client:
        client.wait_for_service()
        names = {m.name for m in client.maps()}
    assert "good" in names and "tampered" not in names
    assert not (store / "half.yaml.tmp").exists() and not (store / "orphan.0123456789ab.pgm").exists()


def test_the_store_and_memory_limits_refuse_an_upload_and_name_the_limit(processes, network, tmp_path):
    processes.add(serve(network, "--store", str(tmp_path / "store"), "--store-limit", "0.005"))
    with PlannerClient(connect=[network], timeout=10) as client:
        client.wait_for_service()
        with pytest.raises(PlannerError) as info:
            client.upload_map("too_big", occupancy_grid=door_grid())
        assert info.value.code == "invalid_map" and "--store-limit" in info.value.message
        assert "too_big" not in {m.name for m in client.maps()}
    processes.add(serve(network, "--maps-memory", "0.02", "--prefix", "small"))
    with PlannerClient(connect=[network], timeout=10, prefix="small") as client:
        client.wait_for_service()
        client.upload_map("fits", occupancy_grid=door_grid())  # 14 KiB of cells and values, of 20
        with pytest.raises(PlannerError) as info:
            client.upload_map("one_too_many", occupancy_grid=door_grid(box_at=40))
        assert info.value.code == "invalid_map" and "--maps-memory" in info.value.message


def test_a_protected_map_is_not_replaced_by_another_instances_upload(processes, network):
    protected = processes.add(serve(network, "--protect-maps"))
    open_one = processes.add(serve(network))
    with PlannerClient(connect=[network], timeout=10) as client:
        client.wait_for_service(2)
        original = client.map_info("door", instance_id(protected)).hash
        client.upload_map("door", occupancy_grid=door_grid(box_at=40), instance=instance_id(open_one), wait=None)
        changed = wait_until(lambda: client.map_info("door", instance_id(open_one)).hash != original, 10,
                             "the upload on the open instance")
        # The refusal is logged once the replica has reached the protected instance: only then
        # does its unchanged hash say anything.
        wait_until(lambda: "not installed: protected" in protected.output(), 10, "the protected instance's refusal")
        assert changed and client.map_info("door", instance_id(protected)).hash == original


# ------------------------------------------------------------------------------ in-process


def test_a_replica_round_trips_exactly_and_garbage_is_invalid_map():
    door = load_map(MAPS / "door.yaml")
    back, version = decode_replica(encode_replica(door, "7720144196761250992/3e7ca5"))
    assert version == "7720144196761250992/3e7ca5" and back.grid_hash() == door.grid_hash()
    assert np.array_equal(back.occupancy, door.occupancy) and back.origin == door.origin
    for payload in (b"", b"not a zip", encode_replica(door, "no-slash")):
        with pytest.raises(PlanningError) as info:
            decode_replica(payload)
        assert info.value.code.value == "invalid_map"


def test_versions_order_by_time_then_by_instance_and_files_come_first():
    assert version_order(None) < version_order("1/a") < version_order("2/a") < version_order("10/a")
    assert version_order("5/a") < version_order("5/b")
    with pytest.raises(ValueError):
        version_order("yesterday")


def test_the_store_is_map_servers_format(tmp_path):
    """A store's YAML loads with --maps too (and with map_server): the version rides along."""
    from planner_service.service.map_archive import MapArchive

    door = load_map(MAPS / "door.yaml")
    MapArchive(tmp_path, 10**7).save(door, "5/abc")
    assert load_map(tmp_path / "door.yaml").grid_hash() == door.grid_hash()
    assert MapArchive(tmp_path, 10**7).load()[0][1] == "5/abc"
    assert Path(tmp_path / "door.yaml").read_text().startswith("image: door.")
