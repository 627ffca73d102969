from __future__ import annotations

import multiprocessing.util
import shutil
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from ompl import util as ou

from planner_service.planning.maps import load_map
from planner_service.tools.processes import Processes

ou.setLogLevel(ou.LogLevel.LOG_ERROR)

REPO = Path(__file__).resolve().parent.parent
MAPS = REPO / "maps"
TB3_YAML = MAPS / "turtlebot3_world.yaml"
# The classic exercise's query, for the shortest path as the exercise asks for it (a test of the
# default clearance sets "clearance": None, the defaults).
CLASSIC = {"map": "turtlebot3_world", "start": [-1.5, -1.5, 0.0], "goal": [1.5, 1.5],
           "goal_tolerance": 0.1, "robot_radius": 0.0525, "clearance": {"weight": 0}}


OURS = ("planner-service-", "pymp-", "tmp", "ps-", "worlds-")  # what this suite's processes name things
SHM, TMP = Path("/dev/shm"), Path(tempfile.gettempdir())
LEFT_BEFORE = pytest.StashKey[tuple]()


def leavable(folder: Path, prefixes: tuple[str, ...] = ()) -> set[str]:
    """The entries of ``folder`` (those with one of ``prefixes``, when given): other processes on
    the machine may use the temp folder too."""
    if not folder.is_dir():
        return set()
    return {p.name for p in folder.iterdir() if not prefixes or p.name.startswith(prefixes)}


def pytest_configure(config):
    if not hasattr(config, "workerinput"):  # the run itself, not one of pytest-xdist's workers
        config.stash[LEFT_BEFORE] = (leavable(SHM), leavable(TMP, OURS))


@pytest.hookimpl(hookwrapper=True)
def pytest_sessionfinish(session, exitstatus):
    """The suite leaves /dev/shm and the temp folder as it found them: checked once every test
    and every xdist worker has finished (a worker's files are the suite's files)."""
    yield
    if LEFT_BEFORE not in session.config.stash:
        return
    before = session.config.stash[LEFT_BEFORE]
    own = Path(multiprocessing.util.get_temp_dir()).name  # this process's, removed as pytest exits
    left = {"/dev/shm": leavable(SHM) - before[0],
            str(TMP): {n for n in leavable(TMP, OURS) - before[1] if n != own}}
    if any(left.values()):
        session.config.get_terminal_writer().line(f"FAILED: left behind by the tests: {left}", red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


@pytest.fixture
def short_tmp():
    """A private temp folder with a short path (a forkserver's socket path must fit AF_UNIX's 108 bytes)."""
    folder = Path(tempfile.mkdtemp(prefix="ps-", dir="/tmp"))
    yield folder
    shutil.rmtree(folder)


@pytest.fixture
def processes():
    """Processes a test starts, stopped when it ends, passed or failed."""
    with Processes() as group:
        yield group


@pytest.fixture(scope="session")
def tb3():
    return load_map(MAPS / "turtlebot3_world.yaml")


@pytest.fixture(scope="session")
def bundled_maps(tb3):
    names = ["door", "maze", "forest", "cylinder_arena", "two_cylinders"]
    maps = {name: load_map(MAPS / f"{name}.yaml") for name in names}
    maps[tb3.name] = tb3
    return maps


def write_map(folder: Path, name: str, pixels: np.ndarray, *, resolution=0.05, origin=(0.0, 0.0, 0.0),
              extra: str = "", image_name: str | None = None, ext: str = "pgm") -> Path:
    """Write an image and its map_server YAML; returns the YAML's path."""
    image_name = image_name or f"{name}.{ext}"
    assert cv2.imwrite(str(folder / image_name), pixels)
    yaml_path = folder / f"{name}.yaml"
    yaml_path.write_text(f"image: {image_name}\nresolution: {resolution}\norigin: {list(origin)}\n"
                         f"negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}")
    return yaml_path


def box_map(width: int = 40, height: int = 30) -> np.ndarray:
    """A free grid (254) with a one-cell occupied (0) wall all around."""
    img = np.full((height, width), 254, np.uint8)
    img[0, :] = img[-1, :] = img[:, 0] = img[:, -1] = 0
    return img


def sealed_room_pixels() -> np.ndarray:
    """A 3 m x 2 m box holding a closed room around (2.25, 1.0); the rest is free."""
    img = box_map(60, 40)
    img[10:31, 40] = img[10:31, 50] = 0
    img[10, 40:51] = img[30, 40:51] = 0
    return img
