"""``planner-service bench --service``: the service's own costs, measured on 127.0.0.1.

1. Round-trip overhead over in-process planning: for each request, the client's round trip minus
   the worker's own compute time (reported by the reply), p50 and p99.
2. Throughput: ``requests`` plans from ``clients`` threads at once, ``--workers 1`` against
   ``--workers 2``, both services up at once and their runs alternated ``repeats`` times; medians
   and their ratio; every reply checked.
3. Two instances behind a router: each request answered once, and each instance's share.
4. Memory: proportional set size (PSS, shared pages split between the processes that map them)
   of the service and all its processes, with the bundled maps and with a 2000 x 2000 map.
5. One map on every instance (replication_bench.py): plans after an upload, a late joiner, a
   restart from the stores after SIGKILL, a 2000 x 2000 upload on every instance.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np

from planner_service.service.client import PlannerClient, PlannerError
from planner_service.tools.processes import Process, Processes, endpoint, free_port, router_and_instances
from planner_service.tools.replication_bench import report as replication_report
from planner_service.tools.replication_bench import run_replication_bench

# The transport's workload: a quick plan, the shortest path (the default clearance's margin and its
# estimate would add planning time that the round trip does not measure)
RRT = {"map": "turtlebot3_world", "start": [-1.5, -1.5, 0.0], "goal": [1.5, 1.5], "planner": "rrt",
       "clearance": {"weight": 0}}


def percentile(values, q):
    return float(np.percentile(np.asarray(values), q))


def tree_memory(root_pid: int) -> dict:
    """RSS and PSS in MiB of a process and all its descendants (Linux /proc)."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
        except (OSError, IndexError, ValueError):
            continue
    pids, todo = [], [root_pid]
    while todo:
        pid = todo.pop()
        pids.append(pid)
        todo.extend(children.get(pid, []))
    rss = pss = 0
    for pid in pids:
        try:
            for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
                if line.startswith("Rss:"):
                    rss += int(line.split()[1])
                elif line.startswith("Pss:"):
                    pss += int(line.split()[1])
        except OSError:
            continue
    return {"processes": len(pids), "rss_mib": round(rss / 1024, 1), "pss_mib": round(pss / 1024, 1)}


def start_service(group: Processes, *extra: str) -> tuple[Process, str]:
    """A service listening on a free port of 127.0.0.1 (a queue long enough for the clients)."""
    connect = endpoint(free_port())
    return group.start("serve", "--listen", connect, "--log-level", "warning", "--queue", "64", *extra), connect


def overhead(client, runs: int) -> dict:
    rtts, overheads = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        reply = client.plan(**RRT)
        rtt = time.perf_counter() - t0
        rtts.append(rtt * 1e3)
        overheads.append((rtt - reply.stats.compute_time) * 1e3)
    return {"runs": runs, "rtt_p50_ms": round(percentile(rtts, 50), 3),
            "overhead_p50_ms": round(percentile(overheads, 50), 3),
            "overhead_p99_ms": round(percentile(overheads, 99), 3)}


def throughput(client, requests: int, clients: int) -> dict:
    """``requests`` plans from ``clients`` concurrent clients (each its own PlannerClient, named
    apart as the service counts them, on ``client``'s session)."""
    lock = threading.Lock()
    remaining = [requests]
    ok = [0]
    errors: list[str] = []
    own = [PlannerClient(session=client.session, prefix=client.prefix, timeout=client.timeout) for _ in range(clients)]
    for me in own:  # each knows every instance before it sends (else it falls back to the generic key)
        me.wait_for_service(count=max(1, len(client.instances())))

    def loop(me):
        while True:
            with lock:
                if remaining[0] == 0:
                    return
                remaining[0] -= 1
            try:
                reply = me.plan(**RRT)
                good = reply.status == "exact" and len(reply.path) > 1
                with lock:
                    ok[0] += good
            except Exception as e:  # noqa: BLE001 - counted and reported
                with lock:
                    errors.append(f"{type(e).__name__}: {e}")

    threads = [threading.Thread(target=loop, args=(me,)) for me in own]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - t0
    for me in own:
        me.close()
    return {"requests": requests, "clients": clients, "ok": ok[0], "errors": len(errors),
            "seconds": round(elapsed, 3), "per_second": round(requests / elapsed, 1),
            "first_error": errors[0] if errors else None}


def big_map_upload(client, size: int = 2000) -> None:
    rng = np.random.default_rng(0)
    img = np.full((size, size), 254, np.uint8)
    for _ in range(400):
        x, y = rng.integers(0, size, 2)
        cv2.circle(img, (int(x), int(y)), int(rng.integers(3, 20)), 0, -1)
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 0
    ok, png = cv2.imencode(".png", img)
    client.upload_map("big", yaml_text="image: big.png\nresolution: 0.05\norigin: [0, 0, 0]\n",
                      image=png.tobytes(), timeout=120)


def run_service_bench(args) -> int:
    results: dict = {}
    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731

    say("  services with --workers 1 and --workers 2 ...")
    with Processes() as group:
        (_, connect1), (two, connect2) = start_service(group, "--workers", "1"), start_service(group, "--workers", "2")
        with PlannerClient(connect=[connect1], timeout=30) as c1, PlannerClient(connect=[connect2], timeout=30) as c2:
            for client in (c1, c2):
                client.wait_for_service()
                for _ in range(10):  # warm up: workers import, maps get mapped
                    client.plan(**RRT)
            results["overhead"] = overhead(c1, args.runs)
            # Alternate the two services, several times, and compare medians: one short run each
            # would mostly measure the machine's noise.
            runs = {1: [], 2: []}
            for _ in range(args.repeats):
                for workers, client in ((1, c1), (2, c2)):
                    runs[workers].append(throughput(client, args.requests, args.clients))
            for workers in (1, 2):
                rates = [r["per_second"] for r in runs[workers]]
                results[f"throughput_workers_{workers}"] = {
                    "requests": args.requests, "clients": args.clients, "repeats": args.repeats,
                    "per_second": round(float(np.median(rates)), 1), "per_second_runs": rates,
                    "ok": sum(r["ok"] for r in runs[workers]), "errors": sum(r["errors"] for r in runs[workers])}
            results["memory_bundled_maps"] = tree_memory(two.proc.pid)
            big_map_upload(c2, args.big_map_side)
            far = args.big_map_side * 0.05 - 2.0
            for _ in range(4):  # let both workers plan on it, so they map it
                try:
                    c2.plan("big", start=(2.0, 2.0, 0.0), goal=(far, far), planner="rrt", motion="holonomic",
                            time_limit=2.0)
                except PlannerError:
                    pass
            results["memory_with_2000x2000_map"] = tree_memory(two.proc.pid)
    t1, t2 = results["throughput_workers_1"], results["throughput_workers_2"]
    results["throughput_ratio"] = round(t2["per_second"] / t1["per_second"], 2)

    say("  router + two instances ...")
    with Processes() as group:
        connect, _ = router_and_instances(group, 2, "--workers", "1", "--queue", "64", "--log-level", "warning")
        with PlannerClient(connect=[connect], timeout=30) as client:
            ids = client.wait_for_service(count=2)
            before = {i: client.health(i).served for i in ids}
            scale = throughput(client, args.requests, args.clients)
            served = {i: client.health(i).served - before[i] for i in ids}
            scale["served_by_instance"] = list(served.values())
            scale["answered_once"] = sum(served.values()) == args.requests
            scale["smallest_share"] = round(min(served.values()) / max(1, sum(served.values())), 3)
            results["two_instances"] = scale

    results["replication"] = run_replication_bench(args.runs, say, args.big_map_side)

    print(report(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    return 0


def report(r: dict) -> str:
    o, t1, t2, two = r["overhead"], r["throughput_workers_1"], r["throughput_workers_2"], r["two_instances"]
    m1, m2 = r["memory_bundled_maps"], r["memory_with_2000x2000_map"]
    return "\n".join([
        "", "| measure | value |", "|---|---|",
        f"| round trip, rrt on the classic query (p50) | {o['rtt_p50_ms']:.2f} ms |",
        f"| overhead over in-process planning, p50 / p99 | {o['overhead_p50_ms']:.2f} / "
        f"{o['overhead_p99_ms']:.2f} ms |",
        f"| throughput, --workers 1 ({t1['requests']} requests, {t1['clients']} clients, median of "
        f"{t1['repeats']} runs) | {t1['per_second']:.0f} /s, {t1['ok']} ok, {t1['errors']} errors |",
        f"| throughput, --workers 2 (same, runs alternated) | {t2['per_second']:.0f} /s, {t2['ok']} ok, "
        f"{t2['errors']} errors |",
        f"| throughput ratio, 2 workers / 1 (medians) | {r['throughput_ratio']:.2f}x "
        f"(runs: {min(t2['per_second_runs']) / max(t1['per_second_runs']):.2f}x to "
        f"{max(t2['per_second_runs']) / min(t1['per_second_runs']):.2f}x) |",
        f"| two instances behind a router | {two['per_second']:.0f} /s, served {two['served_by_instance']}, "
        f"answered once: {two['answered_once']}, smallest share {two['smallest_share']:.0%} |",
        f"| memory, bundled maps ({m1['processes']} processes) | PSS {m1['pss_mib']:.0f} MiB "
        f"(RSS sum {m1['rss_mib']:.0f} MiB) |",
        f"| memory, plus a 2000 x 2000 map | PSS {m2['pss_mib']:.0f} MiB (RSS sum {m2['rss_mib']:.0f} MiB) |",
        "", "| one map on every instance | value | target |", "|---|---|---|",
        *replication_report(r["replication"]),
    ])
