"""The start-up sweep tells dead owners from live ones, zombies and reused pids included."""

from __future__ import annotations

import os
import subprocess
import sys

from planner_service.service.leftovers import PREFIX, start_time, sweep_dead_owners
from planner_service.tools.processes import wait_until


def test_a_live_process_has_a_start_time_and_a_zombie_has_none():
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    wait_until(lambda: open(f"/proc/{child.pid}/stat").read().rsplit(")", 1)[1].split()[0] == "Z",
               what="the child to exit unreaped")
    assert start_time(os.getpid()) is not None
    assert start_time(child.pid) is None
    child.wait()
    assert start_time(child.pid) is None


def test_the_sweep_removes_dead_and_reused_pids_and_keeps_the_living(tmp_path):
    mine = tmp_path / f"{PREFIX}{os.getpid()}-{start_time(os.getpid())}"
    reused = tmp_path / f"{PREFIX}{os.getpid()}-{start_time(os.getpid()) - 1}"  # same pid, another start
    dead = tmp_path / f"{PREFIX}{2**22 + 1}-123"  # above the kernel's pid limit: never alive
    other = tmp_path / "planner-service-notes"
    for folder in (mine, reused, dead, other):
        (folder / "pymp-x").mkdir(parents=True)
    assert set(sweep_dead_owners(str(tmp_path))) == {reused, dead}
    assert mine.exists() and other.exists() and not reused.exists() and not dead.exists()
