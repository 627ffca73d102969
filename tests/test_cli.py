"""The command line as a user runs it: a real process, its output and its exit code."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from planner_service.tools.processes import Process, endpoint, free_port
from tests.conftest import MAPS, TB3_YAML, box_map, write_map
from tests.exact_geometry import check_path

CLASSIC = ["--map", "turtlebot3_world", "--start", "-1.5", "-1.5", "0", "--goal", "1.5", "1.5"]


def cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "planner_service", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_plan_json_prints_exactly_the_reply_and_no_binding_noise(tb3):
    out = cli("plan", *CLASSIC, "--planner", "rrt", "--motion", "dubins", "--seed", "4", "--json")
    assert out.returncode == 0, out.stderr
    reply = json.loads(out.stdout)
    assert reply["status"] == "exact" and reply["planner"] == "RRT"
    check_path(reply, {"start": [-1.5, -1.5, 0.0], "goal": [1.5, 1.5], "motion": "dubins"}, TB3_YAML)
    assert "leaked" not in out.stderr and out.stderr == ""


def test_a_yaml_path_works_as_the_map(tmp_path):
    out = cli("plan", "--map", str(MAPS / "door.yaml"), "--start", "1", "1.5", "0", "--goal", "5", "1.5",
              "--planner", "rrt", "--motion", "holonomic", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["map"] == "door"


@pytest.mark.parametrize("args, code, error", [
    (["--goal", "0", "0"], 2, "goal_invalid"),
    (["--map", "nowhere"], 2, "unknown_map"),
    (["--planner", "astar"], 2, "unknown_planner"),
    (["--time-limit", "-1"], 2, "invalid_request"),
])
def test_errors_exit_2_with_the_error_object(args, code, error):
    argv = CLASSIC + args
    out = cli("plan", *argv, "--json")
    assert out.returncode == code
    body = json.loads(out.stdout)
    assert body["error"]["code"] == error and body["error"]["message"]
    assert "Traceback" not in out.stderr


def test_no_solution_exits_1(tmp_path):
    img = box_map(60, 40)
    img[1:-1, 30] = 0  # a wall right across
    yaml = write_map(tmp_path, "split", img)
    out = cli("plan", "--map", str(yaml), "--start", "0.5", "1", "0", "--goal", "2.5", "1",
              "--planner", "rrt", "--time-limit", "0.3")
    assert out.returncode == 1
    assert "no_solution" in out.stderr and "Traceback" not in out.stderr


def test_plot_writes_a_png(tmp_path):
    png = tmp_path / "plan.png"
    out = cli("plan", *CLASSIC, "--planner", "rrtstar", "--motion", "holonomic", "--time-limit", "0.2",
              "--clearance", "0", "--plot", str(png))
    assert out.returncode == 0, out.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "m," in out.stdout and str(png) in out.stdout


def test_bench_prints_the_table_and_writes_json(tmp_path):
    result = tmp_path / "bench.json"
    out = cli("bench", *CLASSIC, "--planners", "rrt,informed_rrtstar", "--motion", "holonomic", "--runs", "3",
              "--time-limit", "0.2", "--target-length", "4.6", "--clearance", "0", "--baseline", "--json", str(result),
              timeout=120)
    assert out.returncode == 0, out.stderr
    assert "| planner | motion | success |" in out.stdout
    assert "point checks/s" in out.stdout
    assert "- rrt, holonomic:" in out.stdout and "than per-state checks" in out.stdout
    rows = json.loads(result.read_text())["results"]
    assert [r["planner"] for r in rows] == ["rrt", "rrt (per-state)", "informed_rrtstar",
                                            "informed_rrtstar (per-state)"]
    # The same seeds and the same spacing: on straight segments both validators decide alike.
    assert rows[0]["length_median"] == rows[1]["length_median"]
    for r in rows:
        assert {"planner", "motion", "time_limit", "runs", "success", "time_mean", "time_median",
                "length_mean", "length_median"} <= set(r)
        assert r["runs"] == 3 and r["success"] == 3
    assert rows[2]["target_reached"] >= 1 and rows[2]["time_to_target"] is not None
    assert "3/3" in out.stderr  # progress


@pytest.mark.parametrize("flags, keys", [
    (["--ros2", "--runs", "5"], {"map_install", "get_plan", "compute_path_to_pose", "cancel"}),
    (["--service", "--runs", "10", "--requests", "20", "--repeats", "1", "--clients", "2", "--big-map-side", "400"],
     {"overhead", "throughput_ratio", "two_instances", "memory_bundled_maps"}),
    (["--mapping", "--runs", "2"], {"scans", "uploads"}),
    (["--answers", "--cases", "classic", "--runs", "1"], {"runs", "rows", "replans"}),
    (["--suite", "--clearance", "0.15", "--cases", "classic", "--motions", "holonomic", "--runs", "1"],
     {"preferred", "rows"}),
    (["--mazes", "1", "--maze-cells", "3", "--runs", "1", "--planners", "informed_rrtstar_lattice", "--time-limit",
      "0.5"], {"mazes", "rows", "unsolved_by_every_planner"}),
])
def test_each_benchmark_runs_end_to_end_on_a_small_budget(tmp_path, flags, keys):
    """The benchmark commands the README's figures come from still run (a changed API breaks
    this test, not a benchmark found broken later)."""
    result = tmp_path / "bench.json"
    out = cli("bench", *flags, "--json", str(result), timeout=120)
    assert out.returncode == 0, out.stdout[-1000:] + out.stderr[-1000:]
    assert keys <= set(json.loads(result.read_text()))


def test_the_real_log_benchmark_replays_each_log_scores_fr079_and_draws_each_map(tmp_path):
    result, pictures = tmp_path / "real.json", tmp_path / "maps"
    out = cli("bench", "--slam", "--real", "--scans", "120", "--json", str(result), "--plot", str(pictures),
              timeout=120)
    assert out.returncode in (0, 1), out.stderr[-2000:]  # 1: on 120 scans most relations cannot be scored
    logs = {r["log"]: r for r in json.loads(result.read_text())["logs"]}
    assert set(logs) == {"fr079", "mit-csail"}
    assert all(r["scans_with_pose"] == r["scans"] == 120 for r in logs.values())
    assert logs["fr079"]["relations"]["scored"] > 10 and logs["fr079"]["relations"]["translation_m"]["mean"] < 0.1
    assert "| fr079, over the 1685 relations |" in out.stdout and "GMapping" in out.stdout
    assert {p.name for p in pictures.iterdir()} == {"slam_real_fr079.png", "slam_real_mit-csail.png"}


def test_an_unexpected_error_exits_2_with_one_line_and_no_traceback(tmp_path):
    out = cli("plan", *CLASSIC, "--planner", "rrt", "--plot", str(tmp_path / "no-such-folder" / "plan.png"))
    assert out.returncode == 2
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert out.stderr.startswith("planner-service: error: FileNotFoundError")


def test_serve_stopped_by_sigterm_leaves_no_temporary_folder(short_tmp):
    tmp = short_tmp
    service = Process("serve", "--listen", endpoint(free_port()), "--workers", "1",
                      env={**os.environ, "TMPDIR": str(tmp)}).wait_ready()
    assert any(tmp.glob("planner-service-*/pymp-*")), "the worker pool's forkserver keeps its socket there"
    assert service.stop() == 0
    assert list(tmp.iterdir()) == []


def test_the_soak_bench_runs_its_chaos_and_loses_no_answer(tmp_path):
    result = tmp_path / "soak.json"
    out = cli("bench", "--service", "--soak", "400", "--clients", "3", "--json", str(result), timeout=180)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "chaos: SIGKILL one instance" in out.stderr and "chaos: restart the router" in out.stderr
    report = json.loads(result.read_text())
    assert sum(report["kinds"].values()) == 400
    assert report["outcomes"].get("unanswered", 0) == 0 and report["outcomes"].get("answered twice", 0) == 0
    assert report["outcomes"].get("internal", 0) == 0 and report["outcomes"]["ok"] > 0
    assert report["served_after_kill_s"] is not None and report["served_after_router_restart_s"] is not None
