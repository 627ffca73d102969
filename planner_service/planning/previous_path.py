"""A request's ``previous_path`` (PROTOCOL.md): the rest of the path the robot is driving, as the
waypoints of an earlier reply, rejoined from the start and followed as far as it is still valid.

The waypoints come rounded (the controller sends them to 0.1 mm and 1e-4 rad), and a car's path is
mostly arcs of its tightest turn. Between two waypoints 5 cm apart on such an arc, rounded, the
motion model's curve may need a loop (a Dubins car cannot turn tighter): joined waypoint by
waypoint, such a path was a string of 1.3 m loops, refused, and every Dubins replan planned anew.
So the path is taken in runs: from a waypoint, the farthest later one that the motion model's own
curve reaches in the length of the waypoints' arcs on the way (``waypoint_arcs``; within
RUN_GAP) and passing near each (``follows``): the same curve, up to the rounding. Waypoints that
no curve reaches so (on a tightest turn) are passed over, up to a turn's full circle on. A robot
that turns in place follows the waypoints themselves (its motions are segments: no loops).
"""

from __future__ import annotations

import math

import numpy as np

JOIN_REACH = 1.0  # [m] from the start, where a previous path may be rejoined
JOIN_DETOUR = 1.2  # a rejoining motion at most this much longer than the straight line
RUN_GAP = 1e-3  # [m] a run's curve at most this much longer or shorter than the waypoints' arcs (the rounding)
RUN_DEVIATION = 0.005  # [m] from a waypoint (``follows``)
RUN_WORK = 60  # curves measured or sampled per waypoint at most, finding the runs (``runs``)


def previous_path(problem) -> tuple[object, bool] | None:
    """The request's previous path from the start as an OMPL path, as far as it is still valid (at
    least two states), and whether it reaches the goal; None when not even its first motion is."""
    req, model = problem.request, problem.model
    start = model.state(*req.start)
    waypoints = np.asarray(req.previous_path, float)
    poses = [model.state(*pose) for pose in waypoints]
    join = rejoin(model, start, poses, waypoints[:, :2])
    if join is None:
        return None
    poses, waypoints = poses[join:], waypoints[join:]
    ends = runs(model, poses, waypoints) if model.has_heading else list(range(len(poses)))
    states = [start] + [poses[i] for i in ends]
    path = problem.valid_prefix(states)
    if path.getStateCount() < 2:
        return None
    whole = path.getStateCount() == len(states) and ends[-1] == len(poses) - 1
    return path, whole and problem.goal.isSatisfied(states[-1])


def rejoin(model, start, poses: list, xy: np.ndarray) -> int | None:
    """Where the robot rejoins the previous path: the first of its poses (``xy`` their positions;
    from the nearest one on, within JOIN_REACH of the start) that a motion of at most JOIN_DETOUR
    times the straight distance reaches: a robot a little off its path goes back onto it smoothly,
    not by a loop (a Dubins curve to a pose just beside it is one)."""
    distance = np.hypot(*(xy - np.array(model.xy(start))).T)
    nearest = int(np.argmin(distance))
    for j in range(nearest, len(poses)):
        if distance[j] > JOIN_REACH:
            break
        if model.length(start, poses[j]) <= JOIN_DETOUR * distance[j] + 0.01:
            return j
    return None


def waypoint_arcs(waypoints: np.ndarray) -> np.ndarray:
    """The length of the circular arc (a line if straight) from each waypoint to the next that turns
    by their headings' difference: a Dubins or Reeds-Shepp curve's own length between two of its
    poses close together, forwards or in reverse."""
    chord = np.hypot(*np.diff(waypoints[:, :2], axis=0).T)
    turn = np.abs(np.remainder(np.diff(waypoints[:, 2]) + np.pi, 2 * np.pi) - np.pi)
    return chord / np.sinc(turn / (2 * np.pi))  # chord x (turn / 2) / sin(turn / 2)


def runs(model, poses: list, waypoints: np.ndarray) -> list[int]:
    """The indices of the waypoints that end the runs (see the module's docstring), the first
    waypoint's counted: the farthest run first (by bisection), and a nearer one where no run goes on from there
    (a path that ends on a tightest turn is reached from before the turn). Where none reaches the
    last waypoint, as far as any goes. The search measures or samples at most RUN_WORK curves a
    waypoint (a path whose end no run reaches would otherwise try every waypoint before it, each
    with a run to the end: minutes for a straight 40 m long); past that, as far as it has come."""
    along = np.concatenate(([0.0], np.cumsum(waypoint_arcs(waypoints))))
    passing = 2 * math.pi * model.turning_radius  # how far beyond a run's end another is looked for
    last, budget = len(poses) - 1, [RUN_WORK * len(poses)]

    def ends_from(a: int):
        """Where a run from waypoint a may end, the farthest first (lazily: whether the curve passes
        near the waypoints on the way is asked of each in turn)."""
        reached, j = [], a + 1
        while j <= last and along[j] - along[reached[-1] if reached else a] <= passing + RUN_GAP:
            if abs(model.length(poses[a], poses[j]) - (along[j] - along[a])) <= RUN_GAP:
                reached.append(j)
            j += 1
        budget[0] -= j - a

        def followed(i: int) -> bool:
            budget[0] -= reached[i] - a
            return budget[0] >= 0 and follows(model, poses, waypoints, along, a, reached[i])

        # The farthest that the curve follows, by bisection: on a long, nearly straight path a
        # curve may be as long as the waypoints' arcs for tens of metres yet leave them (a bend
        # straightened), and trying each end back in turn spent the whole budget on the first
        # waypoint (a warehouse path, 640 ends). Then the nearer ones, in turn.
        lo, hi = -1, len(reached) - 1
        if hi >= 0 and not followed(hi):
            while hi - lo > 1 and budget[0] >= 0:
                mid = (lo + hi) // 2
                lo, hi = (mid, hi) if followed(mid) else (lo, mid)
        else:
            lo = hi
        if lo >= 0:  # followed, and paid for: yielded even if the bisection spent the budget
            yield reached[lo]
        for i in range(lo - 1, -1, -1):
            if budget[0] < 0:
                return
            if followed(i):
                yield reached[i]

    chain, dead, farthest = [(0, ends_from(0))], set(), [0]
    while chain and chain[-1][0] < last and budget[0] >= 0:
        end = next(chain[-1][1], None)
        if end is None:
            dead.add(chain.pop()[0])
        elif end not in dead:
            chain.append((end, ends_from(end)))
            if end > farthest[-1]:
                farthest = [a for a, _ in chain]
    return [a for a, _ in chain] if chain and chain[-1][0] == last else farthest


def follows(model, poses: list, waypoints: np.ndarray, along: np.ndarray, a: int, b: int) -> bool:
    """Whether the motion model's curve from waypoint a to b passes within RUN_DEVIATION of each
    waypoint between, where it has come as far along: as long as they, it may still be another
    curve (a path that bends round a tree one way and back, straightened, is only millimetres
    shorter than the bend)."""
    run = along[b] - along[a]
    if b - a < 2 or run <= 0:
        return True
    on_curve = model.poses_at(poses[a], poses[b], (along[a + 1:b] - along[a]) / run)[:, :2]
    return bool(np.all(np.hypot(*(on_curve - waypoints[a + 1:b, :2]).T) <= RUN_DEVIATION))
