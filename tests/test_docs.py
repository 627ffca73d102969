"""The docs cannot rot: every Python snippet of the README and of docs/ runs, the shell commands
marked for it run as written (on loopback, each with a time limit), the README stays a front
page, and nothing the docs show points at a file that is not there.

A fence is preceded by a marker when it needs one: ``<!-- docs-test: run -->`` (a shell block to
run), ``<!-- docs-test: with-service -->`` (run with ``serve`` on tcp/127.0.0.1:7447, the
address the snippet uses, started first; a shell block's own ``serve &`` is that service),
``<!-- docs-test: background -->`` (a shell block whose ``... &`` lines are started as written,
each waited for until it says it is ready, then the rest run), ``<!-- docs-test: starts (why) -->``
(a long job, e.g. a whole log's replay: each command is started as written and stopped once it
reports progress), ``<!-- docs-test: skip (why) -->`` (a Python block that is a fragment, not a
program). An unmarked shell block is shown, not run.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from planner_service.tools.processes import Process

pytestmark = pytest.mark.xdist_group("docs")  # the snippets use tcp/127.0.0.1:7447, one at a time

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"(?:<!-- docs-test: ([\w-]+)[^>]*-->\s*\n)?^```(\w*)\n(.*?)^```", re.S | re.M)
SERVICE = "tcp/127.0.0.1:7447"
# As a reader runs them: in the venv (the docs' bare program names, planner-sim and so on, found there)
VENV_ON_PATH = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}


def fences():
    for page in PAGES:
        text = page.read_text()
        for m in FENCE.finditer(text):
            line = text.count("\n", 0, m.start(2)) + 1
            yield f"{page.relative_to(ROOT)}:{line}", m.group(1), m.group(2), m.group(3)


PYTHON = [(where, marker, code) for where, marker, lang, code in fences() if lang == "python" and marker != "skip"]
SHELL = [(where, marker, code) for where, marker, lang, code in fences()
         if lang == "sh" and marker in ("run", "with-service", "background", "starts")]


def commands(code: str) -> list[str]:
    """The block's commands: continuation lines joined, comments dropped."""
    joined = re.sub(r"\\\n\s*", " ", code)
    return [line.split(" #")[0].strip() for line in joined.splitlines() if line.strip() and not line.startswith("#")]


@pytest.fixture
def workspace(tmp_path):
    """A folder like the clone's root (its .venv, maps and logs linked), so commands run as
    written and what they write lands here."""
    (tmp_path / ".venv").mkdir()
    (tmp_path / ".venv" / "bin").symlink_to(Path(sys.executable).parent)
    for name in ("maps", "data", "docker"):
        (tmp_path / name).symlink_to(ROOT / name)
    return tmp_path


def service_if(marker: str | None):
    return Process("serve", "--listen", SERVICE, "--workers", "1").wait_ready() if marker == "with-service" else None


@pytest.mark.parametrize("where, marker, code", PYTHON, ids=[p[0] for p in PYTHON])
def test_each_python_snippet_runs(where, marker, code, workspace):
    service = service_if(marker)
    try:
        script = workspace / "snippet.py"
        script.write_text(code)
        out = subprocess.run([sys.executable, str(script)], cwd=workspace, capture_output=True, text=True,
                             timeout=120, env={"PYTHONPATH": str(ROOT), "PATH": str(Path(sys.executable).parent)})
    finally:
        if service:
            service.stop()
    assert out.returncode == 0, f"{where}:\n{out.stderr[-2000:]}"


@pytest.mark.parametrize("where, marker, code", SHELL, ids=[s[0] for s in SHELL])
def test_each_marked_command_runs_as_written(where, marker, code, workspace):
    service = service_if(marker)
    background = []
    try:
        for command in commands(code):
            if marker == "starts":
                starts_and_makes_progress(command, workspace)
                continue
            if command.endswith("&"):
                if marker == "background":
                    background.append(start_ready(command[:-1], workspace))
                continue  # with-service: the service the marker started
            out = subprocess.run(shlex.split(command), cwd=workspace, capture_output=True, text=True, timeout=120,
                                 env=VENV_ON_PATH)
            assert out.returncode == 0, f"{where}: {command}\n{out.stderr[-2000:]}"
    finally:
        for proc in reversed(background):
            proc.terminate()
            proc.wait(10)
        if service:
            service.stop()


def starts_and_makes_progress(command: str, cwd: Path, timeout: float = 60.0) -> None:
    """A long command as written: it must print a progress line (``... N scans ...``, every long
    job of ours reports on stderr) or end well; then it is stopped."""
    proc = subprocess.Popen(shlex.split(command), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=VENV_ON_PATH)
    seen: list[str] = []
    progress = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            seen.append(line)
            if re.search(r"\d+ (scans|runs|goals)\b", line):
                progress.set()
        progress.set()  # it ended

    threading.Thread(target=read, daemon=True).start()
    try:
        assert progress.wait(timeout), f"{command}: no progress in {timeout:g} s:\n{''.join(seen)[-2000:]}"
        assert proc.poll() in (None, 0), f"{command} failed:\n{''.join(seen)[-2000:]}"
    finally:
        proc.terminate()
        proc.wait(10)
        proc.stdout.close()


def start_ready(command: str, cwd: Path, timeout: float = 30.0) -> subprocess.Popen:
    """Start a command as written (its program from the workspace's .venv/bin); return once it
    prints its ready line (every program of ours does), or fail saying what it printed."""
    proc = subprocess.Popen(shlex.split(command), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=VENV_ON_PATH)
    lines, ready = [], threading.Event()

    def read():
        for line in proc.stdout:
            lines.append(line)
            if " ready" in line:
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    if not ready.wait(timeout):
        proc.kill()
        pytest.fail(f"{command}: not ready in {timeout:g} s:\n{''.join(lines)[-2000:]}")
    return proc


def test_there_are_snippets_to_run():
    assert len(PYTHON) >= 3 and len(SHELL) >= 2


def test_the_readme_is_a_front_page_and_its_links_and_pictures_exist():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.encode()) <= 15_000
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", readme):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target


def test_every_section_of_the_old_readme_has_a_home_in_the_docs():
    """The headings the README had before it became a front page, each now in a docs page."""
    text = "\n".join(p.read_text() for p in PAGES)
    for heading in ("Planning from the command line", "The service (zenoh)", "Riding through outages",
                    "ROS 2: the same parts on ROS topics", "On a real robot", "Map as you go",
                    "Real logs, scored as the field does", "Where things are", "Additions to the contract",
                    "Hardening: crashes, fuzz and hostile clients", "Planning that holds up",
                    "Dependencies, and why each is there"):
        assert heading in text, heading


def test_the_docs_site_builds_strictly(tmp_path):
    """``mkdocs build --strict``: a broken link, a missing page or include fails it. The
    benchmark tables are written from docs/*.json first, as ``make docs`` does, and the README's
    headline figures must be the files' (``--check``: a figure typed by hand fails here)."""
    tables = subprocess.run([sys.executable, str(ROOT / "docs" / "make_tables.py"), "--check"], capture_output=True,
                            text=True, timeout=120)
    assert tables.returncode == 0, tables.stderr[-2000:]
    out = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                         cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-3000:]
    assert (tmp_path / "site" / "slam" / "index.html").exists()
