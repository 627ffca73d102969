"""Loading ROS map_server maps as map_server does, and refusing bad ones clearly."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from planner_service.planning.maps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    load_map,
    load_maps_dir,
    map_from_occupancy_grid,
    map_from_upload,
    occupancy_grid,
)
from planner_service.protocol.errors import ErrorCode, PlanningError
from tests.conftest import MAPS, box_map, write_map


def test_turtlebot3_world_loads_with_its_metadata(tb3):
    assert (tb3.width, tb3.height, tb3.resolution) == (384, 384, 0.05)
    assert tb3.origin == (-10.0, -10.0, 0.0)
    pixels = cv2.imread(str(MAPS / "turtlebot3_world.pgm"), cv2.IMREAD_UNCHANGED)
    # map_saver writes 254 free, 0 occupied, 205 unknown.
    assert np.array_equal(tb3.cells == FREE, pixels == 254)
    assert np.array_equal(tb3.cells == OCCUPIED, pixels == 0)
    assert np.array_equal(tb3.cells == UNKNOWN, pixels == 205)
    info = tb3.info()
    assert info.bounds == pytest.approx([-10.0, -10.0, 9.2, 9.2])
    assert info.free_fraction == pytest.approx(np.mean(pixels == 254), abs=1e-6)


def one_row_map(tmp_path, values, extra="", dtype=np.uint8, ext="pgm"):
    img = np.array([values], dtype=dtype)
    return load_map(write_map(tmp_path, "m", img, extra=extra, ext=ext))


def test_trinary_thresholds_are_strict_like_map_server(tmp_path):
    # occ = 1 - p/255: 205 -> 0.19608 (not < free 0.196: unknown), 206 -> 0.192 (free),
    # 90 -> 0.647 (not > occupied 0.65: unknown), 89 -> 0.651 (occupied).
    m = one_row_map(tmp_path, [255, 206, 205, 90, 89, 0])
    assert m.cells[0].tolist() == [FREE, FREE, UNKNOWN, UNKNOWN, OCCUPIED, OCCUPIED]
    assert m.occupancy[0].tolist() == [0, 0, -1, -1, 100, 100]


def test_negate_inverts_the_shades(tmp_path):
    m = one_row_map(tmp_path, [255, 0, 128], extra="")
    assert m.cells[0].tolist() == [FREE, OCCUPIED, UNKNOWN]
    yaml = tmp_path / "m.yaml"
    yaml.write_text(yaml.read_text().replace("negate: 0", "negate: 1"))
    assert load_map(yaml).cells[0].tolist() == [OCCUPIED, FREE, UNKNOWN]


def test_scale_mode_keeps_intermediate_occupancy_and_alpha_as_unknown(tmp_path):
    img = np.zeros((1, 4, 4), np.uint8)
    img[0, :, :3] = [[255] * 3, [0] * 3, [128] * 3, [255] * 3]
    img[0, :, 3] = [255, 255, 255, 0]  # the last pixel is transparent
    m = load_map(write_map(tmp_path, "m", img, extra="mode: scale\n", ext="png"))
    expected_mid = round((1 - 128 / 255 - 0.196) / (0.65 - 0.196) * 100)
    assert m.occupancy[0].tolist() == [0, 100, expected_mid, -1]
    assert m.cells[0].tolist() == [FREE, OCCUPIED, UNKNOWN, UNKNOWN]


def test_raw_mode_reads_pixel_values_as_occupancy_percent(tmp_path):
    m = one_row_map(tmp_path, [0, 19, 50, 65, 100, 255], extra="mode: raw\n")
    assert m.occupancy[0].tolist() == [0, 19, 50, 65, 100, -1]
    assert m.cells[0].tolist() == [FREE, FREE, UNKNOWN, OCCUPIED, OCCUPIED, UNKNOWN]


@pytest.mark.parametrize("ext", ["pgm", "png"])
def test_sixteen_bit_images_use_their_full_range(tmp_path, ext):
    m = one_row_map(tmp_path, [65535, 0, 32768], dtype=np.uint16, ext=ext)
    assert m.cells[0].tolist() == [FREE, OCCUPIED, UNKNOWN]


def test_colour_png_is_averaged(tmp_path):
    img = np.zeros((1, 2, 3), np.uint8)
    img[0, 0] = (255, 255, 255)
    img[0, 1] = (255, 0, 0)  # average 85: occ 0.667 -> occupied
    m = load_map(write_map(tmp_path, "m", img, ext="png"))
    assert m.cells[0].tolist() == [FREE, OCCUPIED]


def test_pgm_header_comments_and_image_path_relative_to_yaml(tmp_path, monkeypatch):
    pixels = box_map(6, 4)
    data = b"P5\n# a comment\n# another one\n6 4\n# and one here\n255\n" + pixels.tobytes()
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "img.pgm").write_bytes(data)
    yaml = tmp_path / "sub" / "m.yaml"
    yaml.write_text("image: img.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\nnegate: 0\n"
                    "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    monkeypatch.chdir(tmp_path)
    m = load_map(yaml)
    assert (m.width, m.height) == (6, 4)
    assert np.array_equal(m.cells == OCCUPIED, pixels == 0)
    yaml.write_text(yaml.read_text().replace("img.pgm", str(tmp_path / "sub" / "img.pgm")))
    assert np.array_equal(load_map(yaml).cells, m.cells)


def test_row_zero_is_the_top_of_the_map(tmp_path):
    img = np.full((4, 6), 254, np.uint8)
    img[0, 0] = 0  # top-left pixel
    m = load_map(write_map(tmp_path, "m", img, resolution=1.0, origin=(10.0, 20.0, 0.0)))
    field = m.clearance()
    assert field.at(10.5, 23.5) == 0.0  # inside the top-left cell
    # The bottom-left cell is free: only the map's edges, 0.5 m away, limit it.
    assert 0.5 - field.resolution * 1.5 <= field.at(10.5, 20.5) <= 0.5


def bad(tmp_path, yaml_text=None, image: bytes | None = None, name="bad"):
    if image is not None:
        (tmp_path / f"{name}.pgm").write_bytes(image)
    yaml = tmp_path / f"{name}.yaml"
    yaml.write_text(yaml_text if yaml_text is not None else
                    f"image: {name}.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
                    "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    with pytest.raises(PlanningError) as info:
        load_map(yaml)
    assert info.value.code is ErrorCode.INVALID_MAP
    assert str(yaml) in info.value.message
    return info.value.message


def good_pgm(w=8, h=6) -> bytes:
    return f"P5\n{w} {h}\n255\n".encode() + box_map(w, h).tobytes()


YAML = "image: bad.pgm\nresolution: {res}\norigin: {origin}\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"


@pytest.mark.parametrize("yaml_text, image, expected", [
    (None, None, "cannot read its image"),
    (None, good_pgm()[:-10], "truncated"),
    (None, b"P5\n8 6\n", "truncated PGM header"),
    (None, b"this is not an image at all", "neither PGM/PPM nor PNG"),
    (None, b"", "empty"),
    (YAML.format(res=0, origin="[0, 0, 0]"), good_pgm(), "'resolution' must be from 0.001 to 10.0"),
    (YAML.format(res=-0.05, origin="[0, 0, 0]"), good_pgm(), "'resolution' must be from 0.001 to 10.0"),
    (YAML.format(res=".nan", origin="[0, 0, 0]"), good_pgm(), "'resolution' must be a finite number"),
    (YAML.format(res="fine", origin="[0, 0, 0]"), good_pgm(), "'resolution' must be a finite number"),
    (YAML.format(res=0.05, origin="[0, 0, 0.5]"), good_pgm(), "rotated map origins"),
    (YAML.format(res=0.05, origin="[0, 0]"), good_pgm(), "'origin' must be [x, y, yaw]"),
    ("image: bad.pgm\norigin: [0, 0, 0]\n", good_pgm(), "missing key(s) resolution"),
    ("- just\n- a list\n", None, "not a mapping"),
    ("image: [unclosed\n", None, "not valid YAML"),
    (YAML.format(res=0.05, origin="[0, 0, 0]") + "mode: fancy\n", good_pgm(), "'mode' must be one of"),
    (YAML.format(res=0.05, origin="[0, 0, 0]").replace("0.196", "0.9"), good_pgm(), "thresholds"),
    (None, b"P5\n4 4\n255\n" + bytes(16), "no free cell"),
])
def test_bad_maps_are_refused_with_the_file_and_the_problem(tmp_path, yaml_text, image, expected):
    assert expected in bad(tmp_path, yaml_text, image)


def test_a_bad_map_in_a_folder_does_not_stop_the_others(tmp_path):
    write_map(tmp_path, "good", box_map())
    (tmp_path / "broken.yaml").write_text("image: nothing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    maps, problems = load_maps_dir(tmp_path)
    assert list(maps) == ["good"]
    assert len(problems) == 1 and "broken.yaml" in problems[0]


def test_upload_of_yaml_text_and_image_bytes_matches_the_file(tmp_path, tb3):
    yaml_text = (MAPS / "turtlebot3_world.yaml").read_text()
    image = (MAPS / "turtlebot3_world.pgm").read_bytes()
    m = map_from_upload(yaml_text, image, "uploaded")
    assert np.array_equal(m.cells, tb3.cells) and m.origin == tb3.origin


def test_occupancy_grid_rows_start_at_the_bottom_left():
    grid = {"width": 3, "height": 2, "resolution": 0.5, "origin": [1.0, 2.0, 0.0],
            "data": [0, 100, -1,     # bottom row (y in [2, 2.5))
                     19, 65, 50]}    # top row
    m = map_from_occupancy_grid(grid, "g")
    assert m.cells.tolist() == [[FREE, OCCUPIED, UNKNOWN], [FREE, OCCUPIED, UNKNOWN]]
    assert m.occupancy.tolist() == [[19, 65, 50], [0, 100, -1]]
    assert m.bounds == (1.0, 2.0, 2.5, 3.0)
    assert occupancy_grid(m.occupancy, m.resolution, m.origin) == {**grid, "origin": [1.0, 2.0, 0.0]}


@pytest.mark.parametrize("grid, expected", [
    ({"width": 2, "height": 2, "resolution": 0.1, "origin": [0, 0, 0], "data": [0, 0, 0]}, "width x height"),
    ({"width": 2, "height": 1, "resolution": 0.1, "origin": [0, 0, 0], "data": [0, 101]}, "from -1 to 100"),
    ({"width": 2, "height": 1, "resolution": 0.1, "origin": [0, 0, 0], "data": [0, 0.5]}, "from -1 to 100"),
    ({"width": 2, "height": 1, "resolution": math.inf, "origin": [0, 0, 0], "data": [0, 0]}, "finite"),
    ({"width": 0, "height": 1, "resolution": 0.1, "origin": [0, 0, 0], "data": []}, "positive integer"),
    ({"width": 2, "height": 1, "origin": [0, 0, 0], "data": [0, 0]}, "missing field(s) resolution"),
    ({"width": 2, "height": 1, "resolution": 0.1, "origin": [0, 0, 0], "data": [100, -1]}, "no free cell"),
])
def test_bad_occupancy_grids_are_refused(grid, expected):
    with pytest.raises(PlanningError) as info:
        map_from_occupancy_grid(grid, "g")
    assert info.value.code is ErrorCode.INVALID_MAP and expected in info.value.message


@pytest.mark.parametrize("cells, seed", [(2, 0), (5, 3), (8, 11)])
def test_a_random_perfect_maze_is_a_tree_of_corridors_with_free_ends(cells, seed):
    """bench --mazes: every cell open, exactly cells^2 - 1 walls removed (one route between any
    two cells), 0.4 m corridors, the start and goal in free cells."""
    from planner_service.tools.maze_bench import CELL, RESOLUTION, WALL, perfect_maze

    world, start, goal = perfect_maze(cells, seed)
    step, wall = round(CELL / RESOLUTION), round(WALL / RESOLUTION)
    free = world.cells == 0
    centre = wall + (step - wall) // 2
    assert all(free[centre + r * step, centre + c * step] for r in range(cells) for c in range(cells))
    mid_wall = wall // 2  # the middle of the wall between two cells, at the middle of their shared side
    openings = sum(free[centre + r * step, (c + 1) * step + mid_wall] for r in range(cells) for c in range(cells - 1)) \
        + sum(free[(r + 1) * step + mid_wall, centre + c * step] for r in range(cells - 1) for c in range(cells))
    assert openings == cells * cells - 1
    assert free[:, centre].sum() >= step - wall  # a corridor is 0.4 m wide: 20 cells at 0.02 m
    for x, y in (start[:2], goal[:2]):
        row, col = int((world.height * RESOLUTION - y) / RESOLUTION), int(x / RESOLUTION)
        assert free[row, col]
