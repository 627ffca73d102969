"""Reproducible planning with OMPL's one-per-process seed.

OMPL takes ``RNG.setSeed`` only before its first random number in a process; after that the seed
is ignored. So a seeded request either runs in a process that has not planned yet (the seed is set
first), or in a fresh child process forked from a server process that never plans.
"""

from __future__ import annotations

import multiprocessing

from ompl import util as ou

_used = False
_context = None


def mark_used() -> None:
    """Note that this process has started OMPL's random numbers."""
    global _used
    _used = True


def seed_this_process(seed: int) -> bool:
    """Seed OMPL here if this process has not planned yet; False if it is too late."""
    global _used
    if _used:
        return False
    _used = True
    ompl_seed = seed + 1  # OMPL refuses 0 (it would use 1, so 0 and 1 would plan alike)
    ou.RNG.setSeed(ompl_seed)
    return ou.RNG.getSeed() == ompl_seed


def fresh_context():
    """A multiprocessing context whose children start from a process that never planned."""
    global _context
    if _context is None:
        _context = multiprocessing.get_context("forkserver")
        # What a worker needs, loaded once: a fresh worker (one replaced after a cancel) plans at once.
        _context.set_forkserver_preload(["planner_service.planning.pipeline", "scipy.spatial"])
    return _context


def in_fresh_process(fn, *args, **kwargs):
    """Run ``fn(*args, **kwargs)`` in a fresh child process and return (or raise) what it does."""
    parent, child = fresh_context().Pipe(duplex=False)
    process = fresh_context().Process(target=_child, args=(child, ou.getLogLevel(), fn, args, kwargs),
                                      daemon=True)
    process.start()
    child.close()
    try:
        ok, value = parent.recv()
    except EOFError:
        process.join()
        raise RuntimeError(f"planning process died (exit code {process.exitcode})") from None
    finally:
        parent.close()
    process.join()
    if ok:
        return value
    raise value


def _child(conn, log_level, fn, args, kwargs):
    ou.setLogLevel(log_level)
    try:
        result = (True, fn(*args, **kwargs))
    except BaseException as e:  # noqa: BLE001 - everything goes back to the parent
        result = (False, e)
    conn.send(result)
    conn.close()
