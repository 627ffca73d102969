"""``planner-service bench --service --soak N``: N mixed requests from several clients against two
instances behind a router on 127.0.0.1, with chaos late in the run: one instance is SIGKILLed at
60% of the requests, the router is restarted at 80%.

Reports the survivor's memory (PSS): its growth over the quiet stretch (after a warm-up of 10%
of the requests, until the first chaos event), which is what a leak shows in, and the steps the
chaos adds (the survivor takes the dead instance's clients and their maps); whether every query
was answered exactly once; the errors by code (those within a few seconds of a chaos event
counted apart); how soon a request succeeded after each event.
"""

from __future__ import annotations

import json
import math
import random
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import orjson

from planner_service.planning.catalog import resolve_map
from planner_service.planning.maps import occupancy_grid
from planner_service.service.client import PlannerClient, PlannerError, PlannerTimeout, ServiceUnavailable
from planner_service.service.leftovers import sweep_dead_owners
from planner_service.tools.processes import Processes, endpoint, free_port
from planner_service.tools.service_bench import RRT, tree_memory

MIX = {"plan": 0.6, "bad_json": 0.15, "validate": 0.15, "upload": 0.1}
CHAOS_WINDOW = 5.0  # seconds after a chaos event in which requests sent are put down to it
VALIDATE = orjson.dumps({"map": "turtlebot3_world", "path": [[-1.5, -1.5, 0.0], [-1.4, -1.5, 0.0]]})


class Tally:
    def __init__(self):
        self.lock = threading.Lock()
        self.kinds: Counter = Counter()
        self.outcomes: Counter = Counter()  # "ok", an error code, "unanswered", "answered twice"
        self.chaos_outcomes: Counter = Counter()
        self.events: list[list[float]] = []  # [began, ended]: an outage lasts until its part is back
        self.started = time.monotonic()
        self.unanswered: list[tuple[float, str]] = []  # when (s from the start), and of which kind

    def begin_event(self) -> list[float]:
        """A chaos event starting now, under way until ``end_event``."""
        with self.lock:
            self.events.append([time.monotonic(), math.inf])
            return self.events[-1]

    def end_event(self, event: list[float]) -> float:
        with self.lock:
            event[1] = time.monotonic()
            return event[1]

    def add(self, kind: str, outcome: str, started: float) -> None:
        """One request's outcome; it counts as near chaos when an event was under way while it was in
        flight or ended up to CHAOS_WINDOW before it was sent (a query the restart dropped times out
        later). A router restart that took longer than the window once put the requests of its last
        second down as unanswered away from chaos."""
        now = time.monotonic()
        with self.lock:
            self.kinds[kind] += 1
            in_chaos = any(began <= now and started <= ended + CHAOS_WINDOW for began, ended in self.events)
            (self.chaos_outcomes if in_chaos and outcome != "ok" else self.outcomes)[outcome] += 1
            if outcome in ("unanswered", "answered twice"):
                self.unanswered.append((round(now - self.started, 2), kind))


def one_request(client: PlannerClient, kind: str, grid: dict) -> str:
    """Send one request of ``kind``; its outcome."""
    if kind in ("bad_json", "validate"):  # a plain get: count the replies themselves
        key, payload = ("plan", b"{not json") if kind == "bad_json" else ("validate", VALIDATE)
        replies = list(client.session.get(f"{client.prefix}/{key}", payload=payload, timeout=10.0))
        answers = [r for r in replies if r.ok is not None or r.err.payload.to_bytes() != b"Timeout"]
        if len(answers) != 1:
            return "unanswered" if not answers else "answered twice"
        if answers[0].ok is not None:
            return "ok"
        return orjson.loads(answers[0].err.payload.to_bytes())["error"]["code"]
    try:
        if kind == "plan":
            client.plan(**RRT)
        else:
            client.upload_map(f"soak-{client.name}", occupancy_grid=grid)
        return "ok"
    except (PlannerTimeout, ServiceUnavailable):
        return "unanswered"
    except PlannerError as e:
        return e.code.value  # the table said "ErrorCode.BUSY" where the bad_json rows said "invalid_request"


def until_served(client: PlannerClient, since: float, limit: float = 30.0) -> float | None:
    """Seconds from ``since`` until a plan request succeeds (None if none within ``limit``)."""
    while time.monotonic() - since < limit:
        try:
            client.plan(**RRT, time_limit=0.2)
            return round(time.monotonic() - since, 3)
        except PlannerError:
            time.sleep(0.05)
    return None


def run_soak(args) -> int:
    total, clients = args.soak, max(1, args.clients)
    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    truth = resolve_map("turtlebot3_world")
    grid = occupancy_grid(truth.occupancy, truth.resolution, truth.origin)
    tally, memory, result = Tally(), [], {}
    done = [0]
    rng = random.Random(0)
    plan = [rng.choices(list(MIX), weights=list(MIX.values()))[0] for _ in range(total)]
    with Processes() as group:
        connect = endpoint(free_port())
        router = group.start("router", "--listen", connect)
        serve = ("serve", "--mode", "client", "--connect", connect, "--workers", "1", "--queue", "16",
                 "--log-level", "warning")
        survivor, victim = group.start(*serve), group.start(*serve)
        own = [PlannerClient(connect=[connect], timeout=15, name=f"soak{i}") for i in range(clients)]
        probe = PlannerClient(connect=[connect], timeout=15, name="probe")
        probe.wait_for_service(count=2)
        lock = threading.Lock()

        def worker(me: PlannerClient) -> None:
            while True:
                with lock:
                    if done[0] >= total:
                        return
                    kind = plan[done[0]]
                    done[0] += 1
                    if done[0] % max(1, total // 10) == 0:
                        say(f"  {done[0]}/{total} requests")
                started = time.monotonic()
                tally.add(kind, one_request(me, kind, grid), started)

        def sample_memory() -> None:
            t0 = time.monotonic()
            while done[0] < total:
                memory.append((round(time.monotonic() - t0, 1), done[0], tree_memory(survivor.proc.pid)["pss_mib"]))
                time.sleep(1.0)

        threads = [threading.Thread(target=worker, args=(me,)) for me in own]
        sampler = threading.Thread(target=sample_memory, daemon=True)
        say(f"  soak: {total} requests from {clients} clients, two instances behind a router ...")
        t0 = time.monotonic()
        for t in threads + [sampler]:
            t.start()
        wait_for(lambda: done[0] >= total * 6 // 10)
        say("  chaos: SIGKILL one instance")
        kill = tally.begin_event()
        victim.proc.kill()
        tally.end_event(kill)
        result["served_after_kill_s"] = until_served(probe, kill[0])
        wait_for(lambda: done[0] >= total * 8 // 10)
        say("  chaos: restart the router")
        outage = tally.begin_event()  # before the stop: requests fail from the moment it begins
        group.stop(router)
        router = group.start("router", "--listen", connect)
        back = tally.end_event(outage)
        result["router_outage_s"] = round(back - outage[0], 3)
        result["served_after_router_restart_s"] = until_served(probe, back)
        for t in threads:
            t.join()
        result["seconds"] = round(time.monotonic() - t0, 1)
        for me in own + [probe]:
            me.close()
    sweep_dead_owners()  # the killed instance's temp folder (a next serve would sweep it too)
    result.update(requests=total, clients=clients, kinds=dict(tally.kinds), outcomes=dict(tally.outcomes),
                  outcomes_near_chaos=dict(tally.chaos_outcomes), memory=memory_summary(memory, total))
    print(report(result))
    if args.json:
        chaos_at = [[round(t - tally.started, 2) for t in event] for event in tally.events]
        Path(args.json).write_text(json.dumps({**result, "memory_samples": memory, "unanswered_at": tally.unanswered,
                                               "chaos_at": chaos_at}, indent=2))
    return 0


def wait_for(condition, period: float = 0.05) -> None:
    while not condition():
        time.sleep(period)


def memory_summary(samples: list[tuple[float, int, float]], total: int) -> dict:
    """The survivor's PSS: after warm-up (10% of the requests), just before the first chaos event
    (60%), and at the end."""
    quiet = [s for s in samples if total // 10 <= s[1] < total * 6 // 10]
    if len(quiet) < 2:
        return {"samples": len(samples)}
    (_, n0, warm), (_, n1, before) = quiet[0], quiet[-1]
    return {"samples": len(samples), "after_warm_up_mib": warm, "before_chaos_mib": before,
            "end_mib": samples[-1][2], "max_mib": max(s[2] for s in samples),
            "quiet_requests": n1 - n0, "quiet_growth_mib": round(before - warm, 1),
            "quiet_growth_per_10k_mib": round((before - warm) * 10_000 / max(1, n1 - n0), 2)}


def report(r: dict) -> str:
    m, o, c = r["memory"], r["outcomes"], r["outcomes_near_chaos"]
    unanswered = o.get("unanswered", 0) + o.get("answered twice", 0)
    return "\n".join([
        "", "| measure | value | target |", "|---|---|---|",
        f"| requests ({', '.join(f'{k} {v}' for k, v in r['kinds'].items())}) | {r['requests']} from "
        f"{r['clients']} clients in {r['seconds']} s | |",
        f"| outcomes away from chaos | {', '.join(f'{k} {v}' for k, v in sorted(o.items()))} | |",
        f"| unanswered or answered twice, away from chaos | {unanswered} | 0 |",
        f"| internal errors away from chaos | {o.get('internal', 0)} | 0 |",
        f"| outcomes during a chaos event or within {CHAOS_WINDOW:g} s of its end | "
        f"{', '.join(f'{k} {v}' for k, v in sorted(c.items())) or 'none'} | (reported) |",
        f"| survivor PSS, quiet stretch: after warm-up / before chaos ({m.get('quiet_requests', 0)} requests) | "
        f"{m.get('after_warm_up_mib', 0):.1f} / {m.get('before_chaos_mib', 0):.1f} MiB (growth "
        f"{m.get('quiet_growth_mib', 0):+.1f} MiB, "
        f"{m.get('quiet_growth_per_10k_mib', 0):+.2f} MiB per 10 000 requests) "
        f"| growth <= 5 MiB |",
        f"| survivor PSS at the end (after taking the killed instance's clients) | {m.get('end_mib', 0):.1f} MiB | |",
        f"| a request served after SIGKILL of one instance | {r['served_after_kill_s']} s | 1 s |",
        f"| a request served after the router is back (it was down {r['router_outage_s']} s) | "
        f"{r['served_after_router_restart_s']} s | 3 s |",
    ])
