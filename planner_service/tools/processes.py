"""Service and router processes on 127.0.0.1, started and awaited (for the tests and the benchmarks)."""

from __future__ import annotations

import resource
import signal
import socket
import subprocess
import sys
import threading
import time

STACKS_PRINTED = 3.0  # [s] for a stalled process to print its threads' stacks after SIGABRT


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


class Process:
    """A ``planner-service`` subcommand (or another module's command line), ready once it prints
    its ready line."""

    def __init__(self, *args: str, ready: str = "ready", module: str = "planner_service", env: dict | None = None):
        self.args = args
        # -X faulthandler: a process that will not stop is sent SIGABRT first, and prints each of
        # its Python threads' stacks (where it hangs) before it is killed.
        self.proc = subprocess.Popen([sys.executable, "-X", "faulthandler", "-m", module, *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        self.lines: list[str] = []
        self._ready = threading.Event()
        self._marker = ready
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            if self._marker in line:
                self._ready.set()
        self._ready.set()

    def wait_ready(self, timeout: float = 30.0) -> Process:
        """Wait for the ready line; a process that does not get there is stopped, then reported."""
        if not self._ready.wait(timeout) or self.proc.poll() is not None:
            try:
                self.stop(timeout=5.0)
            finally:
                raise RuntimeError(f"{self.args} did not start:\n" + "\n".join(self.lines))
        return self

    def output(self) -> str:
        return "\n".join(self.lines)

    def stop(self, timeout: float = 10.0) -> int:
        """SIGTERM, and its exit code; a process that does not stop within ``timeout`` is killed,
        then reported with its last lines (where its shutdown stalled)."""
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self._print_stacks_and_kill()
            last = "\n".join(self.lines[-80:])
            raise RuntimeError(f"{self.args} did not stop within {timeout:g} s of SIGTERM (killed); "
                               f"its last lines:\n{last}") from None

    def _print_stacks_and_kill(self) -> None:
        resource.prlimit(self.proc.pid, resource.RLIMIT_CORE, (0, 0))  # the stacks, not a core file
        self.proc.send_signal(signal.SIGABRT)
        try:
            self.proc.wait(STACKS_PRINTED)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(STACKS_PRINTED)  # the stacks read (its workers may hold the pipe open longer)


class Processes:
    """Processes started together and stopped together, last first, whatever happens."""

    def __init__(self):
        self.running: list[Process] = []

    def start(self, *args: str, module: str = "planner_service", env: dict | None = None) -> Process:
        return self.add(Process(*args, module=module, env=env))

    def add(self, process: Process) -> Process:
        """Take charge of a started process (it is stopped with the others), once it is ready."""
        self.running.append(process)
        return process.wait_ready()

    def stop(self, process: Process) -> int:
        self.running.remove(process)
        return process.stop()

    def __enter__(self) -> Processes:
        return self

    def __exit__(self, *exc) -> None:
        """Stop every process, last first, even when one of them will not stop (it is killed, and
        the first such problem is raised once all are stopped)."""
        problem = None
        while self.running:
            try:
                self.running.pop().stop()
            except Exception as e:  # noqa: BLE001 - the others must still be stopped
                problem = problem or e
        if problem is not None:
            raise problem


def router_and_instances(group: Processes, count: int, *serve_args: str) -> tuple[str, list[Process]]:
    """A router on a free port and ``count`` service instances connected to it (started at once)."""
    connect = endpoint(free_port())
    group.start("router", "--listen", connect)
    instances = [Process("serve", "--mode", "client", "--connect", connect, *serve_args) for _ in range(count)]
    group.running.extend(instances)
    for instance in instances:
        instance.wait_ready()
    return connect, instances


def service(port: int, *extra: str) -> Process:
    return Process("serve", "--listen", endpoint(port), *extra)


def wait_until(predicate, timeout: float = 10.0, what: str = "condition"):
    """Poll ``predicate`` until true (for states only visible by asking, such as a new worker)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")
