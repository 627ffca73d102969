"""``planner-service bench --chaos``: the whole drive under scripted faults, on loopback.

Router, service, simulator and controller as processes, the classic drive (turtlebot3_world,
Burger limits); 8 s after the robot starts moving, one fault:

- ``router 2 s`` / ``router 10 s``: the router SIGKILLed and started again on its port after that long;
- ``service``: the planning instance SIGKILLed and started again at once (the drive needs it again
  only to replan);
- ``loss 30%``: the simulator's and the controller's links pass through a lossy UDP forwarder
  (lossy_link.py) that drops 30% of the datagrams each way for 5 s;
- ``beyond the grace``: the router killed for good, the controller's grace 3 s: it must stop the
  robot and say why.

For each: reached (or, beyond the grace, stopped with a reason), drive time and the time lost
against a drive without faults, collisions (the simulator's own exact check; none allowed), the
robot's smallest clearance on its true path, and commands other than zero sent while the
controller's pose was stale (from its log; none allowed).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import zenoh

from planner_service.planning.catalog import resolve_map
from planner_service.service.zenoh_config import make_config
from planner_service.tools.lossy_link import LossyUdpLink
from planner_service.tools.processes import Process, Processes, free_port

START, GOAL = ("-1.5", "-1.5", "0"), ("1.5", "1.5")
FAULT_AFTER = 8.0  # s of driving before the fault
BURGER_RADIUS = 0.0525
STALE = 1.0  # the controller's "stale pose" (clients/controller.py POSE_STALE)


@dataclass
class Scenario:
    name: str
    router_down: float | None = None  # s; inf: for good
    kill_service: bool = False
    loss_window: float | None = None  # s of 30% loss
    grace: float | None = None  # the controller's outage grace (its default when None)

    @property
    def expect_reached(self) -> bool:
        return self.grace is None


SCENARIOS = [Scenario("no fault"), Scenario("router 2 s", router_down=2.0), Scenario("router 10 s", router_down=10.0),
             Scenario("service", kill_service=True), Scenario("loss 30%", loss_window=5.0),
             Scenario("beyond the grace", router_down=float("inf"), grace=3.0)]


def run_chaos_bench(args) -> int:
    say = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    rows = []
    for scenario in SCENARIOS:
        say(f"  {scenario.name} ...")
        rows.append(drive_under(scenario))
    baseline = rows[0]["drive_time"]
    for row in rows:
        row["time_lost"] = round(row["drive_time"] - baseline, 2) if row["reached"] else None
    print(report(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0 if all(r["ok"] for r in rows) else 1


def drive_under(scenario: Scenario) -> dict:
    with tempfile.TemporaryDirectory() as tmp, Processes() as group:
        tcp, udp = free_port(), free_port()
        listen = [f"tcp/127.0.0.1:{tcp}", f"udp/127.0.0.1:{udp}"]
        router = group.start("router", *sum((["--listen", e] for e in listen), []))
        connect = listen[0]
        lossy = [LossyUdpLink(udp) for _ in range(2)] if scenario.loss_window else []
        robot_side = [link.endpoint for link in lossy] or [connect, connect]
        instance = group.start("serve", "--mode", "client", "--connect", connect, "--workers", "1",
                               "--log-level", "warning")
        truth_log = Path(tmp) / "sensors.jsonl"
        group.start("--map", "turtlebot3_world", "--pose", *START, "--connect", robot_side[0],
                    "--record-log", str(truth_log), module="clients.sim")
        result, log = Path(tmp) / "drive.json", Path(tmp) / "drive.jsonl"
        controller = subprocess.Popen(
            [sys.executable, "-m", "clients.controller", "--map", "turtlebot3_world", "--goal", *GOAL, "--seed", "1",
             "--connect", robot_side[1], "--result", str(result), "--log", str(log), "--timeout", "90",
             *(["--outage-grace", str(scenario.grace)] if scenario.grace else [])],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            if not moving(connect).wait(60):
                raise RuntimeError(f"{scenario.name}: the robot did not start")
            time.sleep(FAULT_AFTER)  # the scenario's timing: the fault comes this far into the drive
            fault(scenario, group, router, instance, connect, listen, lossy)
            _, err = controller.communicate(timeout=150)
        finally:
            controller.kill()
            for link in lossy:
                link.close()
        summary = json.loads(result.read_text())["summary"]
        steps = [json.loads(line) for line in log.read_text().splitlines()]
        clearance = true_clearance(truth_log)
    stale = sum(1 for s in steps if (s["v"] or s["w"]) and s["pose_age"] > STALE)  # as sent, not as asked
    reached = bool(summary["reached"])
    stopped_with_reason = not reached and "outage grace" in summary["reason"]
    ok = (reached if scenario.expect_reached else stopped_with_reason) and stale == 0 and \
        "collided" not in summary["reason"] and clearance > 0
    return {"scenario": scenario.name, "reached": reached, "reason": summary["reason"],
            "drive_time": summary["drive_time"], "outage_time": summary["outage_time"],
            "outages": summary["outages"], "replans": summary["replans"], "stale_commands": stale,
            "held_commands": summary["held_commands"],
            "collision": "collided" in summary["reason"], "min_clearance": summary["min_clearance"],
            "true_min_clearance": clearance, "ok": ok}


def fault(scenario: Scenario, group: Processes, router: Process, instance: Process, connect: str,
          listen: list[str], lossy: list[LossyUdpLink]) -> None:
    if scenario.router_down is not None:
        kill(group, router)
        if scenario.router_down != float("inf"):
            time.sleep(scenario.router_down)  # the outage
            group.start("router", *sum((["--listen", e] for e in listen), []))
    if scenario.kill_service:
        kill(group, instance)
        group.start("serve", "--mode", "client", "--connect", connect, "--workers", "1", "--log-level", "warning")
    if scenario.loss_window:
        for link in lossy:
            link.loss = 0.3
        time.sleep(scenario.loss_window)  # the loss window
        for link in lossy:
            link.loss = 0.0


def kill(group: Processes, process: Process) -> None:
    process.proc.send_signal(signal.SIGKILL)
    group.stop(process)


def moving(connect: str) -> threading.Event:
    """Set once the robot's pose shows it moving."""
    event = threading.Event()
    session = zenoh.open(make_config(mode="client", connect=[connect]))

    def on_pose(sample):
        if json.loads(sample.payload.to_bytes())["v"] > 0.05:
            event.set()
            threading.Thread(target=session.close, daemon=True).start()

    session.declare_subscriber("robot/robot1/pose", on_pose)
    return event


def true_clearance(truth_log: Path) -> float:
    """The robot disc's smallest clearance along its true path (the simulator's log), on the
    clearance field (a lower bound, at most 1.8 cm cautious)."""
    truth = [line["truth"] for line in map(json.loads, truth_log.read_text().splitlines()) if "truth" in line]
    field = resolve_map("turtlebot3_world").clearance()
    xs, ys = (np.array([p[k] for p in truth]) for k in ("x", "y"))
    return round(float(field.at_many(xs, ys).min()) - BURGER_RADIUS, 4)


def report(rows: list[dict]) -> str:
    lines = ["", "| fault | reached | drive time | time lost | held still | collisions | stale commands | "
             "min clearance | ok |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lost = "-" if r["time_lost"] is None else f"{r['time_lost']:+.1f} s"
        lines.append(f"| {r['scenario']} | {'yes' if r['reached'] else 'no: ' + r['reason']} | "
                     f"{r['drive_time']:.1f} s | {lost} | {r['outage_time']:.1f} s | {int(r['collision'])} | "
                     f"{r['stale_commands']} | {r['true_min_clearance']:.3f} m | {'yes' if r['ok'] else 'NO'} |")
    return "\n".join(lines)
