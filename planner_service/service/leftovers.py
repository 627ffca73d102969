"""Nothing left behind: the service's temporary files live in one folder of its own, and each
start removes the folders of services that died without cleaning up (SIGKILL, the OOM killer).

A folder is named ``planner-service-<pid>-<start time>``: the start time (from /proc) tells a
live owner from a new process that got a dead owner's pid, so a live instance's folder is never
touched. The maps themselves need no sweeping: they are anonymous memory files (mapstore.py).
"""

from __future__ import annotations

import logging
import multiprocessing.util
import os
import re
import shutil
import tempfile
from pathlib import Path

log = logging.getLogger("planner_service.service.leftovers")

PREFIX = "planner-service-"
FOLDER = re.compile(rf"^{PREFIX}(\d+)-(\d+)$")


def start_time(pid: int) -> int | None:
    """The process's start time in clock ticks since boot, or None if there is no such process
    (a zombie counts as none: it holds nothing, it only waits to be reaped)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()  # the name before ")" may hold spaces
    return None if fields[0] in ("Z", "X") else int(fields[19])  # state, field 3; start time, field 22


def own_temp_folder(base: str | None = None) -> Path:
    """This process's folder for temporary files, made now and removed at exit; later temp files
    (multiprocessing's pymp-* folder too) go inside it."""
    folder = Path(base or tempfile.gettempdir()) / f"{PREFIX}{os.getpid()}-{start_time(os.getpid())}"
    folder.mkdir(mode=0o700, exist_ok=True)
    tempfile.tempdir = str(folder)
    # After multiprocessing's own finalizer (priority -100) has removed its pymp-* folder in here.
    multiprocessing.util.Finalize(None, shutil.rmtree, args=(folder,), kwargs={"ignore_errors": True},
                                  exitpriority=-200)
    return folder


def sweep_dead_owners(base: str | None = None) -> list[Path]:
    """Remove the folders whose owner is gone; the ones removed."""
    removed = []
    for folder in Path(base or tempfile.gettempdir()).glob(f"{PREFIX}*"):
        match = FOLDER.match(folder.name)
        if match is None or not folder.is_dir():
            continue
        pid, started = int(match.group(1)), int(match.group(2))
        if start_time(pid) == started:
            continue  # its owner is alive
        shutil.rmtree(folder, ignore_errors=True)
        removed.append(folder)
    if removed:
        log.info("removed %d folder(s) left by services that did not stop cleanly", len(removed))
    return removed
