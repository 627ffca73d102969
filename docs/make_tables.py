"""The docs' benchmark tables, written from the results files the benchmark commands save
(``docs/*.json``), so no figure in the docs is typed by hand: ``make docs`` runs this before
``mkdocs build``, and the pages include ``docs/generated/NAME.md``; it also rewrites the headline
figures of the README and of the site's home page between their markers (``--check``, as the
tests run it, only compares them: the home page's had gone stale, typed once by hand).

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

from clients import mapping_bench  # noqa: E402
from clients.slam import bench as slam_bench  # noqa: E402
from clients.slam import real_bench  # noqa: E402
from planner_service.tools import (  # noqa: E402
    answer_bench,
    bench,
    chaos_bench,
    clearance_bench,
    demo,
    maze_bench,
    ros2_bench,
    service_bench,
    suite,
)


def printed(function, *args) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        function(*args)
    return out.getvalue()


def slam_tables(results) -> str:
    return printed(slam_bench.report, results) + printed(slam_bench.print_solvers, results)


TABLES = {  # results file -> (the command that writes it, its tables from the parsed file)
    "classic-results.json": ("planner-service bench --map turtlebot3_world --start -1.5 -1.5 0 --goal 1.5 1.5 "
                             "--planners rrt,rrtstar,informed_rrtstar --motion holonomic,dubins --runs 40 "
                             "--time-limit 1.0 --no-simplify --clearance 0 --baseline --json docs/classic-results.json",
                             bench.report),
    "chaos-results.json": ("planner-service bench --chaos --json docs/chaos-results.json", chaos_bench.report),
    "service-results.json": ("planner-service bench --service --json docs/service-results.json",
                             service_bench.report),
    "suite-results.json": ("planner-service bench --suite --runs 40 --json docs/suite-results.json", suite.report),
    "suite-car-results.json": ("planner-service bench --suite --planners informed_rrtstar,RRTConnect "
                               "--motions dubins,reeds_shepp --runs 40 --json docs/suite-car-results.json",
                               suite.report),
    "answer-results.json": ("planner-service bench --answers --runs 20 --json docs/answer-results.json",
                            answer_bench.report),
    "clearance-results.json": ("planner-service bench --suite --clearance 0.15 --runs 10 "
                               "--json docs/clearance-results.json", clearance_bench.report),
    "maze-results.json": ("planner-service bench --mazes 8 --runs 5 --json docs/maze-results.json",
                          maze_bench.report),
    "slam-results.json": ("planner-service bench --slam --runs 20 --solvers --json docs/slam-results.json",
                          slam_tables),
    "slam-scanners.json": ("planner-service bench --slam --scanners hokuyo rplidar front180 sparse90 "
                           "--json docs/slam-scanners.json", slam_tables),
    "explore-known-poses.json": ("planner-service demo --explore --known-poses --json docs/explore-known-poses.json",
                                 demo.explore_report),
    "explore-slam.json": ("planner-service demo --explore --json docs/explore-slam.json", demo.explore_report),
    "mapping-results.json": ("planner-service bench --mapping --json docs/mapping-results.json",
                             mapping_bench.report),
    "ros2-results.json": ("planner-service bench --ros2 --runs 200 --json docs/ros2-results.json",
                          lambda saved: ros2_bench.report(saved) + "\n"),
    "slam-real-results.json": ("planner-service bench --slam --real --ablation --json docs/slam-real-results.json",
                               lambda saved: printed(real_bench.report, saved["logs"], saved["ablation"])),
}


README = ROOT / "README.md"
HEADLINE_PAGES = (README, DOCS / "index.md")  # the site's home page repeats the README's figures
HEADLINE_START = "<!-- headline figures: written by docs/make_tables.py from docs/*.json, edit the benchmarks -->"
HEADLINE_END = "<!-- end of the headline figures -->"


def headline() -> str:
    """The README's headline figures, from the results files."""
    service = json.loads((DOCS / "service-results.json").read_text())
    chaos = {r["scenario"]: r for r in json.loads((DOCS / "chaos-results.json").read_text())}
    fr079 = next(r for r in json.loads((DOCS / "slam-real-results.json").read_text())["logs"] if r["log"] == "fr079")
    ros2 = json.loads((DOCS / "ros2-results.json").read_text())
    answer_results = json.loads((DOCS / "answer-results.json").read_text())
    answers = {(r["case"], r["motion"], r["clearance"]): r for r in answer_results["rows"]}
    replans = sorted(r["replan_median_s"] for r in answer_results["replans"])
    kept_d, kept_rs = answers["classic", "dubins", "default"], answers["classic", "reeds_shepp", "default"]
    classic_d, classic_rs = answers["classic", "dubins", "weight 0"], answers["classic", "reeds_shepp", "weight 0"]
    kept = min(kept_d["smallest_clearance_worst"], kept_rs["smallest_clearance_worst"])
    o, after = service["overhead"], service["replication"]["after_upload"]
    rel, odo = fr079["relations"], fr079["odometry_relations"]
    cancel = ros2["cancel"]
    return "\n".join([
        f"- **Answers**: the default plans the classic query for a car over zenoh in "
        f"{kept_d['answer_median_s'] * 1e3:.0f} ms (Dubins) and {kept_rs['answer_median_s'] * 1e3:.0f} ms",
        f"  (Reeds-Shepp) at the median, keeping at least {kept:.2f} m from the pillars; the shortest path",
        f"  in {classic_d['answer_median_s'] * 1e3:.0f} and {classic_rs['answer_median_s'] * 1e3:.0f} ms, at "
        f"{classic_d['ratio_median']:.3f} and {classic_rs['ratio_median']:.3f} x the best known length; a replan",
        f"  that the rest of the path still serves comes back with it in {replans[0] * 1e3:.0f}-"
        f"{replans[-1] * 1e3:.0f} ms (the median per case) (`bench --answers`).",
        f"- **Planning service**: a plan's round trip over zenoh adds {o['overhead_p50_ms']:.1f} ms (median; "
        f"{o['overhead_p99_ms']:.1f} ms p99) to",
        f"  planning in process; after an upload the map is on every one of {after['instances']} instances from "
        f"the first",
        f"  plan ({after['first_plan_ok']} of {after['instances']} first plans, then {after['plans_ok']} of "
        f"{after['plans']}) (`bench --service`).",
        f"- **Outages**: a drive rides through router restarts ({chaos['router 2 s']['time_lost']:.1f} s lost to a "
        f"2 s outage, {chaos['router 10 s']['time_lost']:.1f} s to a",
        "  10 s one), a killed planning instance and a 30% packet-loss window, and never moves on a stale",
        "  pose (`bench --chaos`).",
        "- **SLAM on a real log**: on the Freiburg building 079 log (real SICK scans and wheel odometry),",
        f"  the relations metric of Kuemmerle et al. 2009 puts it at {rel['translation_m']['mean']:.3f} m and "
        f"{rel['rotation_deg']['mean']:.2f} deg mean error over",
        f"  all {rel['scored']} relations (odometry alone: {odo['translation_m']['mean']:.1f} m; GMapping, "
        f"published: 0.061 m), replaying {fr079['faster_than_real_time']:.0f} times",
        "  faster than the log ran (`bench --slam --real`).",
        f"- **Nav2**: a ComputePathToPose goal costs {ros2['compute_path_to_pose']['overhead_p50_ms']:.1f} ms "
        f"(median) over planning; a canceled",
        f"  goal shows CANCELED within {cancel['canceled_worst_ms']:.0f} ms (worst of {cancel['runs']}) "
        f"(`bench --ros2`)."])


def with_headline(text: str) -> str:
    """A page (the README, the site's home) with its headline block rewritten (ValueError if the
    markers are missing)."""
    start, end = text.index(HEADLINE_START) + len(HEADLINE_START), text.index(HEADLINE_END)
    return text[:start] + "\n" + headline() + "\n" + text[end:]


def committed(path: Path) -> str:
    """The date the file was last committed, or 'not committed'."""
    try:
        date = subprocess.run(["git", "log", "-1", "--format=%cs", "--", path.name], cwd=path.parent,
                              capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        date = ""
    return date or "not committed"


def main(argv: list[str]) -> int:
    """``--check``: the pages are not rewritten; exit 1 if their headline figures are not the files'."""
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
    stale = []
    for page in HEADLINE_PAGES:
        text = page.read_text()
        if with_headline(text) == text:
            continue
        stale.append(page.relative_to(ROOT))
        if "--check" not in argv:
            page.write_text(with_headline(text))
            print(f"{page.relative_to(ROOT)}'s headline figures from docs/*.json")
    if "--check" in argv and stale:
        print(f"the headline figures of {', '.join(map(str, stale))} differ from docs/*.json: run make docs",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
