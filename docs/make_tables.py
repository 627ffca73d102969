"""The docs' benchmark tables, written from the results files the benchmark commands save
(``docs/*.json``), so no figure in the docs is typed by hand: ``make docs`` (and ``make test``)
run this before ``mkdocs build``, and the pages include ``docs/generated/NAME.md``.

Each table is printed by the benchmark's own ``report`` function, the one that printed it when
the benchmark ran, with the command that produced the file and the date the file was committed.
"""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))  # run as a script from anywhere

from clients.slam import bench as slam_bench  # noqa: E402
from clients.slam import real_bench  # noqa: E402
from planner_service.tools import chaos_bench, ros2_bench, service_bench, suite  # noqa: E402


def printed(function, *args) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        function(*args)
    return out.getvalue()


def slam_tables(results) -> str:
    return printed(slam_bench.report, results) + printed(slam_bench.print_solvers, results)


TABLES = {  # results file -> (the command that writes it, its tables from the parsed file)
    "chaos-results.json": ("planner-service bench --chaos --json docs/chaos-results.json", chaos_bench.report),
    "service-results.json": ("planner-service bench --service --json docs/service-results.json",
                             service_bench.report),
    "suite-results.json": ("planner-service bench --suite --runs 40 --json docs/suite-results.json", suite.report),
    "slam-results.json": ("planner-service bench --slam --runs 20 --solvers --json docs/slam-results.json",
                          slam_tables),
    "slam-scanners.json": ("planner-service bench --slam --scanners hokuyo rplidar front180 sparse90 "
                           "--json docs/slam-scanners.json", slam_tables),
    "ros2-results.json": ("planner-service bench --ros2 --runs 200 --json docs/ros2-results.json",
                          lambda saved: ros2_bench.report(saved) + "\n"),
    "slam-real-results.json": ("planner-service bench --slam --real --ablation --json docs/slam-real-results.json",
                               lambda saved: printed(real_bench.report, saved["logs"], saved["ablation"])),
}


def committed(path: Path) -> str:
    """The date the file was last committed, or 'not committed'."""
    try:
        date = subprocess.run(["git", "log", "-1", "--format=%cs", "--", path.name], cwd=path.parent,
                              capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        date = ""
    return date or "not committed"


def main() -> int:
    out = DOCS / "generated"
    out.mkdir(exist_ok=True)
    for name, (command, tables) in TABLES.items():
        source = DOCS / name
        body = tables(json.loads(source.read_text()))
        text = (f"<!-- written by docs/make_tables.py from docs/{name}: edit the benchmark, not this -->\n\n"
                f"Measured by `{command}` (results file `docs/{name}`, committed {committed(source)}):\n\n"
                f"{body.strip()}\n")
        (out / name.replace(".json", ".md")).write_text(text)
        print(f"docs/generated/{name.replace('.json', '.md')} from docs/{name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
