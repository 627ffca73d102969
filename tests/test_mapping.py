"""Simulated lidar against hand-made maps, the log-odds mapper, and its saved maps."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from clients.lidar import Lidar, LidarSettings
from clients.mapping import GridSpec, OccupancyGridMapper
from planner_service.planning.maps import FREE, OCCUPIED, UNKNOWN, load_map, map_from_occupancy_grid
from planner_service.tools.map_agreement import map_agreement
from tests.conftest import box_map, write_map


@pytest.fixture
def box(tmp_path):
    return load_map(write_map(tmp_path, "box", box_map(80, 40)))  # 4 m x 2 m, walls one cell thick


def lidar_for(m, **settings):
    return Lidar(m.obstacles(), m.resolution, m.origin[:2], LidarSettings(**settings))


def test_ranges_to_walls_are_right_within_a_quarter_cell(box):
    lidar = lidar_for(box, beams=4)
    east, north, west, south = lidar.ranges(1.0, 0.8, 0.0)
    # Inner faces of the walls: x = 0.05 and 3.95, y = 0.05 and 1.95.
    assert east == pytest.approx(2.95, abs=0.0125)
    assert north == pytest.approx(1.15, abs=0.0125)
    assert west == pytest.approx(0.95, abs=0.0125)
    assert south == pytest.approx(0.75, abs=0.0125)
    # The beams turn with the robot.
    assert lidar.ranges(1.0, 0.8, math.pi / 2)[0] == pytest.approx(north, abs=1e-9)


def test_a_diagonal_and_a_pillar(tmp_path):
    img = box_map(80, 80)
    img[58:62, 58:62] = 0  # a 0.2 m square pillar, x in [2.9, 3.1], y in [0.9, 1.1] (row 0 is the top)
    m = load_map(write_map(tmp_path, "pillar", img))
    lidar = lidar_for(m, beams=8, range_max=5.0)
    ranges = lidar.ranges(1.0, 1.0, 0.0)
    assert ranges[0] == pytest.approx(1.9, abs=0.0125)  # east: the pillar's face at x = 2.9
    # North-east (45 degrees): the corner of the walls at (3.95, 3.95) is 2.95 * sqrt(2) away.
    assert ranges[1] == pytest.approx(2.95 * math.sqrt(2), abs=0.02)


def test_range_limits_and_noise(box):
    near = lidar_for(box, beams=4, range_min=0.12, range_max=1.0)
    east, north, west, south = near.ranges(0.12, 0.8, 0.0)
    assert west == 0.0, "closer than range_min: no valid return"
    assert east == 1.0, "nothing within range_max: range_max"
    noisy = Lidar(box.obstacles(), box.resolution, box.origin[:2], LidarSettings(beams=360, noise=0.01), seed=1)
    clean = lidar_for(box, beams=360)
    diff = noisy.ranges(2.0, 1.0, 0.3) - clean.ranges(2.0, 1.0, 0.3)
    assert 0.005 < np.std(diff) < 0.015


def test_a_scan_message_has_the_laserscan_fields(box):
    scan = lidar_for(box).scan(1.0, 1.0, 0.5, t=3.25)
    assert {"angle_min", "angle_increment", "range_min", "range_max", "ranges", "time"} <= set(scan)
    assert len(scan["ranges"]) == 360 and scan["time"] == 3.25 and scan["pose"] == [1.0, 1.0, 0.5]
    json.dumps(scan)


def synthetic_scan(ranges, range_max=3.5):
    n = len(ranges)
    return {"angle_min": 0.0, "angle_increment": 2 * math.pi / n, "range_min": 0.12, "range_max": range_max,
            "ranges": list(ranges)}


def test_log_odds_update_marks_free_along_beams_and_occupied_at_their_ends():
    mapper = OccupancyGridMapper(GridSpec(40, 40, 0.05, (0.0, 0.0)))  # 2 m x 2 m, row 0 at the bottom
    # From the centre of cell (20, 20): east returns at 0.8 m, north nothing, west invalid, south 0.5 m.
    mapper.update(synthetic_scan([0.8, 3.5, 0.0, 0.5]), (1.025, 1.025, 0.0))
    occ = mapper.occupancy()  # one observation: 30 free, 77 occupied
    assert occ[20, 30] == 30 and occ[20, 36] == 77 and occ[20, 38] == -1, "east: free, hit, unseen beyond"
    assert occ[30, 20] == 30 and occ[39, 20] == 30, "a beam without return clears what it crossed"
    assert occ[20, 10] == -1, "an invalid beam observes nothing"
    assert occ[15, 20] == 30 and occ[10, 20] == 77, "south: free, then the hit"
    assert occ[5, 5] == -1


def test_repeated_observations_saturate_and_can_be_revised():
    mapper = OccupancyGridMapper(GridSpec(40, 40, 0.05, (0.0, 0.0)))
    wall = synthetic_scan([0.5] * 4)
    for _ in range(30):
        mapper.update(wall, (1.025, 1.025, 0.0))
    assert mapper.occupancy()[20, 30] == 98  # clamped: p = 1 - 1 / (1 + e^4)
    assert mapper.occupancy()[20, 25] == 2
    gone = synthetic_scan([0.9] * 4)  # the wall moved back
    for _ in range(10):
        mapper.update(gone, (1.025, 1.025, 0.0))
    assert mapper.occupancy()[20, 30] <= 19, "the old wall's cell is seen free again"
    assert map_from_occupancy_grid(mapper.occupancy_grid(), "m").cells[40 - 1 - 20, 30] == FREE


def test_saved_map_reloads_to_the_same_grid(tmp_path, tb3):
    mapper = OccupancyGridMapper(GridSpec(120, 100, 0.05, (-3.0, -2.5)))
    lidar = lidar_for(tb3)
    for x, y, yaw in [(-1.5, -1.5, 0.0), (-0.5, -1.4, 0.7), (0.4, -0.5, 0.8), (1.5, 1.5, 1.0)]:
        for _ in range(3):
            mapper.update(lidar.scan(x, y, yaw, 0.0), (x, y, yaw))
    yaml_path = mapper.save(tmp_path, "built")
    saved = load_map(yaml_path)
    uploaded = map_from_occupancy_grid(mapper.occupancy_grid(), "built")
    assert saved.origin == uploaded.origin and saved.resolution == uploaded.resolution
    assert np.array_equal(saved.cells, uploaded.cells), "YAML + PGM and the OccupancyGrid say the same"
    score = map_agreement(saved, tb3)
    assert score.free_cells > 2000 and score.seen_surface_cells > 100
    assert score.free_agreement >= 0.95 and score.occupied_precision >= 0.9 and score.occupied_recall >= 0.8
    assert set(np.unique(saved.cells)) <= {FREE, OCCUPIED, UNKNOWN}


def test_a_map_that_never_marks_an_obstacle_scores_no_recall(tb3):
    mapper = OccupancyGridMapper(GridSpec(120, 100, 0.05, (-3.0, -2.5)))
    lidar = lidar_for(tb3)
    for x, y, yaw in [(-1.5, -1.5, 0.0), (-0.5, -1.4, 0.7), (0.4, -0.5, 0.8)]:
        mapper.update(lidar.scan(x, y, yaw, 0.0), (x, y, yaw))
    honest = map_from_occupancy_grid(mapper.occupancy_grid(), "honest")
    blind = map_from_occupancy_grid(mapper.occupancy_grid(), "blind")
    blind.cells[blind.cells == OCCUPIED] = FREE
    good, bad = map_agreement(honest, tb3), map_agreement(blind, tb3)
    assert good.occupied_recall >= 0.8 and bad.occupied_recall == 0.0
    assert bad.free_agreement < good.free_agreement


def test_exploring_with_no_map_and_slam_reaches_the_goal_and_builds_a_good_map(tmp_path):
    """The default explore demo: odometry drifts, planner-slam maps, the controller drives on its pose."""
    out = subprocess.run([sys.executable, "-m", "planner_service", "demo", "--explore", "--explore-dir",
                          str(tmp_path)], capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    summary = json.loads(out.stderr.strip().splitlines()[-1])
    assert summary["reached"] and summary["drive_time"] < 120
    assert summary["true_goal_distance"] < 0.2  # really there, not only by its own estimate
    assert summary["ate_slam"] < 0.05 and summary["end_odometry"] > 2 * summary["end_slam"]
    built = summary["map"]
    assert built["agreement"] >= 0.95 and built["free_agreement"] >= 0.95 and built["occupied_recall"] >= 0.8
    assert summary["min_clearance"] > 0.0
    for name in ("explored.yaml", "trajectory.jsonl", "sensors.jsonl"):
        assert (tmp_path / name).exists()
    assert (tmp_path / "explore.png").stat().st_size > 10_000
    assert load_map(tmp_path / "explored.yaml").width == 120
