"""The robot side's clock: wall time, or simulated time running faster than it.

``PLANNER_SIM_SPEED`` (default 1) is Gazebo's real-time factor for the simulated robot and every
robot-side program that drives it (simulator, controller, navigator, mapper): with 2, a second of
robot time passes in half a second of wall time, so the robot drives the same path with the same
commands in half the time. Each program reads it once, from the environment, so every process of
one run shares it. Service-side time (a plan's time limit, a request's timeout) stays wall time.
"""

from __future__ import annotations

import functools
import os
import threading
import time

MAX_SPEED = 10.0


@functools.cache
def speed() -> float:
    """The factor; a bad value is a ValueError at the first reading of the clock (in a program's
    main, which reports it)."""
    text = os.environ.get("PLANNER_SIM_SPEED", "1")
    try:
        factor = float(text)
    except ValueError:
        raise ValueError(f"PLANNER_SIM_SPEED must be a number, got {text!r}") from None
    if not 0.1 <= factor <= MAX_SPEED:
        raise ValueError(f"PLANNER_SIM_SPEED must be within 0.1 to {MAX_SPEED:g}, got {factor:g}")
    return factor


def monotonic() -> float:
    """Robot seconds, from an arbitrary origin."""
    return time.monotonic() * speed()


def sleep(seconds: float) -> None:
    time.sleep(max(0.0, seconds) / speed())


def wait(event: threading.Event, seconds: float | None) -> bool:
    """``event.wait`` for that many robot seconds."""
    return event.wait(None if seconds is None else max(0.0, seconds) / speed())
