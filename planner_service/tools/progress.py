"""Progress of long benchmark work on stderr: one line rewritten in place on a terminal, one line
per step in a log (a log would otherwise hold every step on one endless line)."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, label: str, total: int, stream=None):
        self.label, self.total = label, total
        self.stream = stream or sys.stderr
        self.in_place = self.stream.isatty()
        self.started = time.perf_counter()

    def update(self, done: int, **counts) -> None:
        extra = "".join(f"  {key} {value:>3}" for key, value in counts.items())
        elapsed = time.perf_counter() - self.started
        line = f"  {self.label:<48} run {done:>3}/{self.total}{extra}  elapsed {elapsed:6.1f} s"
        if self.in_place:
            print(f"\r{line}", end="", file=self.stream, flush=True)
        else:
            print(line, file=self.stream, flush=True)

    def done(self) -> None:
        if self.in_place:
            print(file=self.stream, flush=True)
