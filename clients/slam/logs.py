"""Sensor logs as robots record them, for ``planner-slam replay``: CARMEN logs, rosbag2 bags and
our own JSON lines, the format told by the content (plain, gzip, xz or bzip2: the magic bytes say).

``open_log(path)`` gives a :class:`SensorLog`; its ``events()`` are, in time order, the events
:func:`.sensor_replay.replay` takes: ``{"t", "odom": {"x", "y", "yaw"}}``, ``{"t", "scan": {...}}``
(sensor_msgs/LaserScan fields ``angle_min, angle_max, angle_increment, range_min, range_max,
ranges`` (a float array, no return as ``inf``), ``time`` and, where the log has it, ``pose``: the
odometry at the scan) and ``{"t", "truth": {...}}``.

- **CARMEN** (``.clf``, ``.log``; the Radish and Freiburg benchmark logs). ``FLASER n r1..rn x y
  theta odom_x odom_y odom_theta ipc_timestamp host logger_timestamp`` (the laser's pose, then the
  robot's odometry at the scan), ``RLASER`` the same for the rear laser (used only when there is no
  front laser), ``ROBOTLASER1`` (its own angles and maximum range; ``ROBOTLASER2`` the rear one),
  ``ODOM x y theta tv rv accel ...``, ``TRUEPOS`` (truth, for ``--truth``) and ``PARAM name value``.
  A FLASER scan covers 180 degrees (``laser_front_laser_fov``) from the right, at
  ``laser_front_laser_resolution`` degrees (by default 180 / beams, or 180 / (beams - 1) for an
  odd count: 361 beams are 0.5 degree). Its maximum is ``robot_front_laser_max`` when given; a
  SICK reports 81.91 m for "no return", and such beams, and any at or above the maximum, are
  written as ``inf``. Times are the ipc timestamps (what relations files use). The scanner's mount
  is the laser pose seen from the odometry pose on the lines (the same on every line, or the lines
  are not trusted for it), else ``PARAM robot_frontlaser_offset``.
- **rosbag2** (a folder with metadata.yaml and .mcap or .db3 files, or one .mcap or .db3 file), as
  ``ros2 bag record /scan /odom /tf /tf_static`` writes it on a TurtleBot3, read with rosbags:
  sensor_msgs/msg/LaserScan on the scan topic (the only LaserScan topic, else /scan),
  nav_msgs/msg/Odometry on the odometry topic (/odom, else the only Odometry topic) or, without
  one, the odom -> base_footprint (or base_link) transform on /tf; the scanner's mount from
  /tf_static (the robot's frame -> the scan's header.frame_id, chained; a scanner mounted upside
  down is mirrored). Times are the header stamps; each scan gets the odometry interpolated to its
  stamp as its ``pose``.
- **JSON lines** (``planner-sim --record-log``): :func:`.sensor_replay.parse_event` per line.

Bad input never stops a replay: a malformed line or message is skipped with ``FILE:LINE: why``
(the first ``MAX_WARNINGS`` said, the rest counted at the end), NaN and negative ranges are taken
as no return, a scan with a zero angle increment is skipped, and a message more than
``REORDER_WINDOW`` older than one already given is skipped as time going backwards (closer than
that, messages are put back in time order). A file that cannot be read, or is none of these
formats, is a ValueError saying so in one line.
"""

from __future__ import annotations

import bz2
import gzip
import heapq
import io
import lzma
import math
import re
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .se2 import compose, inverse, wrap
from .sensor_replay import parse_event

MAX_WARNINGS = 10
REORDER_WINDOW = 1.0  # [s]: messages this far out of time order are put back in order; older ones skipped
SICK_NO_RETURN = 81.91  # [m]: what a SICK LMS reports when nothing returned (8.191 m in its mm mode)
MOUNT_AGREEMENT = (0.01, 0.01)  # [m, rad]: laser lines whose mounts spread more are not trusted for it
MAX_INTERPOLATION_GAP = 0.5  # [s] between two odometry messages, to interpolate a scan's pose between them
TF_SURVEY = 200  # /tf messages looked at for the odometry's and the scanner's frames

Warn = Callable[[str], None]


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@dataclass
class SensorLog:
    """A log opened by :func:`open_log`: its format, the scanner's mount when the log says it, and
    its events (read again from the file at each call of :meth:`events`)."""

    path: Path
    format: str  # "carmen", "rosbag2" or "json"
    scanner_mount: tuple[float, float, float] | None  # base -> the scans' frame, when the log says
    mount_source: str  # where the mount came from, or why there is none
    notes: list[str]  # what was found: the laser, the odometry, the topics
    _read: Callable[[Problems], Iterator[tuple[object, dict]]]
    _interpolate: bool = False
    warn: Warn = _stderr
    problems: Counter[str] = field(default_factory=Counter)  # of the last events() run, by kind

    def events(self) -> Iterator[dict]:
        """The log's events in time order; problems are said through ``warn`` and counted in ``problems``."""
        problems = Problems(self.path, self.warn)
        self.problems = problems.counts
        items = _in_time_order(_checked_scans(self._read(problems), problems), problems)
        if self._interpolate:
            items = _scan_poses(items)
        for _, event in items:
            yield event
        problems.finish()

    def describe(self) -> str:
        return f"{self.format}: " + "; ".join(self.notes)


class Problems:
    """Says the first few problems of a log (``FILE:LINE: why``) and counts all of them by kind."""

    def __init__(self, path: Path, warn: Warn):
        self.path, self.warn = path, warn
        self.counts: Counter[str] = Counter()
        self.said = 0

    def where(self, place) -> str:
        return f"{self.path}:{place}" if isinstance(place, int) else f"{self.path}: {place}"

    def report(self, place, why: str, kind: str) -> None:
        self.counts[kind] += 1
        if self.said < MAX_WARNINGS:
            self.said += 1
            self.warn(f"{self.where(place)}: {why}")

    def finish(self) -> None:
        total = sum(self.counts.values())
        if total > self.said:
            kinds = ", ".join(f"{kind} {n}" for kind, n in self.counts.most_common())
            self.warn(f"{self.path}: {total} problems in all, {total - self.said} not shown ({kinds})")


# ------------------------------------------------------------------------------------- opening


def open_log(path: str | Path, scan_topic: str | None = None, odom_topic: str | None = None,
             warn: Warn = _stderr) -> SensorLog:
    """The log at ``path``, its format told by its content; ValueError when it cannot be read or is
    no format this reads. ``scan_topic`` and ``odom_topic`` choose a bag's topics."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{path}: no such file or folder")
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            inside = ", ".join(sorted(p.name for p in path.iterdir())[:8]) or "nothing"
            raise ValueError(f"{path}: a folder, but not a rosbag2 bag (no metadata.yaml; it holds {inside})")
        log = _open_bag(path, scan_topic, odom_topic)
    else:
        head = _head(path)
        kind = _sniff(path, head)
        if kind == "rosbag2":
            wanted = ".mcap" if head.startswith(b"\x89MCAP") else ".db3"
            if path.suffix != wanted:
                raise ValueError(f"{path}: a rosbag2 {wanted} file, but rosbags reads it only under a name ending "
                                 f"in {wanted} (rename it)")
            log = _open_bag(path, scan_topic, odom_topic)
        else:
            if scan_topic or odom_topic:
                warn(f"{path}: --scan-topic and --odom-topic are for bags; a {kind} log has no topics (ignored)")
            log = _open_carmen(path) if kind == "carmen" else _open_json(path)
    log.warn = warn
    return log


def _head(path: Path, size: int = 1 << 16) -> bytes:
    """The first bytes of the file, decompressed when it is compressed."""
    try:
        with _open_binary(path) as f:
            return f.read(size)
    except OSError as e:  # also gzip's and lzma's errors for a damaged compressed file
        raise ValueError(f"{path}: cannot read it ({getattr(e, 'strerror', None) or e})") from None
    except (EOFError, lzma.LZMAError) as e:
        raise ValueError(f"{path}: a damaged compressed file ({e})") from None


def _open_binary(path: Path):
    with open(path, "rb") as f:
        magic = f.read(6)
    if magic[:2] == b"\x1f\x8b":
        return gzip.open(path, "rb")
    if magic == b"\xfd7zXZ\x00":
        return lzma.open(path, "rb")
    if magic[:3] == b"BZh":
        return bz2.open(path, "rb")
    return open(path, "rb")


CARMEN_MESSAGES = {"PARAM", "SYNC", "ODOM", "FLASER", "RLASER", "LASER3", "LASER4", "ROBOTLASER0", "ROBOTLASER1",
                   "ROBOTLASER2", "RAWLASER1", "RAWLASER2", "RAWLASER3", "RAWLASER4", "TRUEPOS", "NMEA-GGA",
                   "NMEA-RMC", "GPSNMEA", "REMISSIONFLASER", "REMISSIONRLASER", "SONAR", "BUMPER", "SCANMARK",
                   "POSITIONLASER", "MARKER", "VECTORMOVE", "ROBOTVELOCITY", "IMU", "BASEVELOCITY"}


def _sniff(path: Path, head: bytes) -> str:
    if head.startswith(b"\x89MCAP") or head.startswith(b"SQLite format 3\x00"):
        return "rosbag2"
    if head.startswith(b"#ROSBAG"):
        raise ValueError(f"{path}: a ROS 1 bag; this reads rosbag2 (convert it: rosbags-convert --src {path.name} "
                         "--dst FOLDER)")
    if b"\x00" not in head:
        text = head.decode("utf-8", "replace").lstrip("\ufeff")
        lines = [line.strip() for line in text.splitlines()[:200] if line.strip()]
        if lines and lines[0].startswith("{"):
            return "json"
        if any(line.split()[0] in CARMEN_MESSAGES for line in lines if not line.startswith("#")) or \
                (lines and lines[0].startswith("# CARMEN")):
            return "carmen"
    expected = "a CARMEN log, a rosbag2 folder or .mcap/.db3 file, or JSON lines"
    if not head:
        raise ValueError(f"{path}: the file is empty (a log is {expected})")
    raise ValueError(f"{path}: not a log this reads ({expected}; it starts with "
                     f"{head[:24].decode('ascii', 'backslashreplace')!r})")


def _lines(path: Path, problems: Problems) -> Iterator[tuple[int, str]]:
    """Numbered text lines; a compressed file cut short or damaged ends the log there, said."""
    number = 0
    try:
        with io.TextIOWrapper(_open_binary(path), encoding="utf-8", errors="replace") as f:
            for number, text in enumerate(f, 1):  # noqa: B007 - the last number is said below
                yield number, text
    except (EOFError, lzma.LZMAError, gzip.BadGzipFile, OSError) as e:
        problems.report(number + 1, f"the file ends here: {type(e).__name__}: {e}", "cut short")


# ------------------------------------------------------------------------------------- JSON lines


def _open_json(path: Path) -> SensorLog:
    def read(problems: Problems) -> Iterator[tuple[object, dict]]:
        for number, text in _lines(path, problems):
            if not text.strip():
                continue
            try:
                event = parse_event(text)
            except ValueError as e:
                problems.report(number, f"skipped: {e}", "malformed lines")
                continue
            yield number, event

    return SensorLog(path, "json", None, "a JSON log has none", ["JSON lines"], read)


# ------------------------------------------------------------------------------------- CARMEN


@dataclass
class _Laser:
    """One CARMEN laser line, parsed."""

    t: float
    kind: str
    ranges: np.ndarray
    laser: np.ndarray  # the laser's pose
    odom: np.ndarray  # the robot's odometry at the scan
    angles: tuple[float, float] | None = None  # (start, resolution) [rad], ROBOTLASER lines only
    range_max: float | None = None  # ROBOTLASER lines only


FRONT, REAR = ("FLASER", "ROBOTLASER1"), ("RLASER", "ROBOTLASER2")


def _floats(words: list[str], what: str) -> np.ndarray:
    try:
        values = np.array([float(w) for w in words])
    except ValueError:
        bad = next(w for w in words if not _is_float(w))
        raise ValueError(f"{what}: {bad!r} is not a number") from None
    return values


def _is_float(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def _count(word: str, what: str) -> int:
    try:
        n = int(word)
    except ValueError:
        raise ValueError(f"{what}: its beam count {word!r} is not a whole number") from None
    if n < 0:
        raise ValueError(f"{what}: a negative beam count ({n})")
    return n


def _finite_pose(values: np.ndarray, what: str) -> np.ndarray:
    if not np.isfinite(values).all():
        raise ValueError(f"{what} is not finite ({' '.join(map(str, values))})")
    return values


def _parse_laser(words: list[str]) -> _Laser:
    kind = words[0]
    if kind in ("FLASER", "RLASER"):
        n = _count(words[1] if len(words) > 1 else "", kind)
        if len(words) < n + 9:
            raise ValueError(f"{kind} with {n} beams needs {n + 11} fields, has {len(words)}")
        values = _floats(words[2:n + 9], kind)
        return _Laser(float(values[n + 6]), kind, values[:n], _finite_pose(values[n:n + 3], "its laser pose"),
                      _finite_pose(values[n + 3:n + 6], "its odometry pose"))
    # ROBOTLASERk laser_type start_angle fov resolution max_range accuracy remission_mode n r1..rn
    # n_remissions rem.. laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv forward_safety
    # side_safety turn_axis timestamp host logger_timestamp
    if len(words) < 9:
        raise ValueError(f"{kind} needs at least 9 fields before its ranges, has {len(words)}")
    header = _floats(words[1:8], kind)
    n = _count(words[8], kind)
    if len(words) < 10 + n:
        raise ValueError(f"{kind} with {n} beams has only {len(words)} fields")
    m = _count(words[9 + n], f"{kind}'s remissions")
    p = 10 + n + m
    if len(words) < p + 12:
        raise ValueError(f"{kind} with {n} beams and {m} remissions needs {p + 14} fields, has {len(words)}")
    ranges = _floats(words[9:9 + n], kind)
    tail = _floats(words[p:p + 12], kind)
    if not np.isfinite(header[1:4]).all():
        raise ValueError(f"{kind}: its start angle, field of view or resolution is not finite")
    return _Laser(float(tail[11]), kind, ranges, _finite_pose(tail[0:3], "its laser pose"),
                  _finite_pose(tail[3:6], "its robot pose"), (float(header[1]), float(header[3])), float(header[4]))


@dataclass
class _Survey:
    """A first pass over a CARMEN log: its PARAMs, which lasers it has, and their mounts as seen on the lines."""

    params: dict[str, str] = field(default_factory=dict)
    kinds: Counter[str] = field(default_factory=Counter)
    mounts: dict[str, list[np.ndarray]] = field(default_factory=dict)
    beams: dict[str, Counter[int]] = field(default_factory=dict)


def _survey(path: Path) -> _Survey:
    survey = _Survey()
    quiet = Problems(path, lambda line: None)
    for _, text in _lines(path, quiet):
        words = text.split()
        if not words or words[0].startswith("#"):
            continue
        kind = words[0]
        survey.kinds[kind] += 1
        if kind == "PARAM" and len(words) >= 3:
            survey.params[words[1]] = words[2]
        elif kind in FRONT + REAR:
            try:
                laser = _parse_laser(words)
            except ValueError:
                continue
            if len(survey.mounts.setdefault(kind, [])) < 2000:
                survey.mounts[kind].append(compose(inverse(laser.odom), laser.laser))
            survey.beams.setdefault(kind, Counter())[len(laser.ranges)] += 1
    return survey


def _param(params: dict[str, str], name: str) -> float | None:
    try:
        value = float(params[name])
    except (KeyError, ValueError):
        return None
    return value if math.isfinite(value) else None


def _open_carmen(path: Path) -> SensorLog:
    survey = _survey(path)
    params = survey.params
    kind = next((k for k in FRONT + REAR if survey.kinds[k]), None)
    if kind is None:
        found = ", ".join(f"{k} {n}" for k, n in survey.kinds.most_common(6)) or "no messages"
        raise ValueError(f"{path}: a CARMEN log without laser lines (FLASER, ROBOTLASER1, RLASER or ROBOTLASER2; "
                         f"it has {found})")
    side = "front" if kind in FRONT else "rear"
    notes = [f"{kind} lines ({survey.kinds[kind]})"]
    ignored = [k for k in FRONT + REAR if k != kind and survey.kinds[k]]
    if ignored:
        notes.append(f"{', '.join(ignored)} lines ignored")
    notes.append(f"ODOM lines ({survey.kinds['ODOM']})" if survey.kinds["ODOM"] else
                 "no ODOM lines: odometry from the laser lines' poses")

    fov = math.radians(_param(params, f"laser_{side}_laser_fov") or 180.0)
    resolution = _param(params, f"laser_{side}_laser_resolution")
    range_max = _param(params, f"robot_{side}_laser_max")
    geometry: dict[int, tuple[float, float]] = {}
    for n in sorted(survey.beams.get(kind, ())):
        by_count = fov / (n - 1 if n % 2 else n) if n > 1 else fov
        step = by_count
        if resolution is not None:
            step = math.radians(resolution)
            if not (abs(step * n - fov) < 1e-6 or abs(step * (n - 1) - fov) < 1e-6):
                notes.append(f"PARAM laser_{side}_laser_resolution {resolution} does not fit {n} beams over "
                             f"{math.degrees(fov):g} degrees: {math.degrees(by_count):g} degree taken")
                step = by_count
        geometry[n] = (-fov / 2, step)
    if kind in ("FLASER", "RLASER"):
        shown = ", ".join(f"{n} beams at {math.degrees(s):g} degree" for n, (_, s) in geometry.items())
        notes.append(f"{math.degrees(fov):g} degrees from {math.degrees(-fov / 2):g} ({shown})")
    if kind in ("FLASER", "RLASER"):
        notes.append(f"range_max {range_max:g} m (PARAM robot_{side}_laser_max)" if range_max is not None else
                     f"range_max {SICK_NO_RETURN} m (a SICK's no return; no PARAM robot_{side}_laser_max)")
    mount, source = _carmen_mount(survey, kind, side)

    def read(problems: Problems) -> Iterator[tuple[object, dict]]:
        for number, text in _lines(path, problems):
            words = text.split()
            if not words or words[0].startswith("#"):
                continue
            try:
                event = _carmen_event(words, kind, geometry, range_max)
            except ValueError as e:
                problems.report(number, f"skipped: {e}", "malformed lines")
                continue
            if event is not None:
                yield number, event

    return SensorLog(path, "carmen", mount, source, notes, read)


def _carmen_mount(survey: _Survey, kind: str, side: str) -> tuple[tuple[float, float, float] | None, str]:
    seen = np.array(survey.mounts.get(kind, []))
    if len(seen):
        middle = np.median(seen, axis=0)
        spread = np.abs(seen - middle)
        spread[:, 2] = np.abs(np.remainder(seen[:, 2] - middle[2] + math.pi, 2 * math.pi) - math.pi)
        if spread[:, :2].max() <= MOUNT_AGREEMENT[0] and spread[:, 2].max() <= MOUNT_AGREEMENT[1]:
            mount = tuple(round(float(v), 4) + 0.0 for v in middle)  # + 0.0: no -0.0
            return mount, f"the {kind} lines (the laser's pose seen from the odometry's)"
    offset = _param(survey.params, f"robot_{side}laser_offset")
    if offset is None:
        return None, (f"the {kind} lines disagree on it and there is no PARAM robot_{side}laser_offset"
                      if len(seen) else "the log has none")
    side_offset = _param(survey.params, f"robot_{side}laser_side_offset") or 0.0
    angle = (_param(survey.params, f"robot_{side}laser_angular_offset") or 0.0) + (math.pi if side == "rear" else 0)
    why = f"the {kind} lines disagree on it, so " if len(seen) else ""
    return (offset, side_offset, wrap(angle)), f"{why}PARAM robot_{side}laser_offset"


def _carmen_event(words: list[str], kind: str, geometry: dict[int, tuple[float, float]],
                  range_max: float | None) -> dict | None:
    message = words[0]
    if message == kind:
        laser = _parse_laser(words)
        if laser.angles is not None:
            start, step = laser.angles
            top = laser.range_max if laser.range_max and laser.range_max > 0 else SICK_NO_RETURN
        else:
            start, step = geometry.get(len(laser.ranges), (-math.pi / 2, math.pi / max(len(laser.ranges), 1)))
            top = range_max if range_max is not None and range_max > 0 else SICK_NO_RETURN
        top = min(top, SICK_NO_RETURN)
        ranges = laser.ranges.copy()
        with np.errstate(invalid="ignore"):
            ranges[ranges >= top] = math.inf
        x, y, yaw = (float(v) for v in laser.odom)
        return {"t": laser.t, "scan": {"angle_min": start, "angle_max": start + step * (len(ranges) - 1),
                                       "angle_increment": step, "range_min": 0.0, "range_max": top, "ranges": ranges,
                                       "time": laser.t, "pose": [x, y, yaw]}}
    if message in ("ODOM", "TRUEPOS"):  # ODOM x y theta tv rv accel t, TRUEPOS x y theta odom_x odom_y odom_theta t
        if len(words) < 8:
            raise ValueError(f"{message} needs at least 8 fields, has {len(words)}")
        values = _floats(words[1:8], message)
        if not np.isfinite(values).all():
            raise ValueError(f"{message}: a value is not finite")
        pose = {"x": float(values[0]), "y": float(values[1]), "yaw": float(values[2])}
        return {"t": float(values[6]), "odom" if message == "ODOM" else "truth": pose}
    if message in CARMEN_MESSAGES or re.fullmatch(r"[A-Z][A-Z0-9_-]*", message):
        return None  # PARAM (surveyed), the other laser, and messages a 2D SLAM has no use for
    raise ValueError(f"not a CARMEN message ({message[:20]!r})")


# ------------------------------------------------------------------------------------- rosbag2

LASER_SCAN, ODOMETRY, TF = "sensor_msgs/msg/LaserScan", "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage"
BASE_FRAMES = ("base_footprint", "base_link")


def _frame(name: str) -> str:
    return name.lstrip("/")


def _seconds(stamp) -> float:
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def _bag_reader(path: Path):
    from rosbags.highlevel import AnyReader

    from planner_service.ros2.messages import TYPES

    try:
        reader = AnyReader([path], default_typestore=TYPES)
        reader.open()
    except Exception as e:  # noqa: BLE001 - rosbags raises several kinds on a bad bag
        why = " ".join(str(e).split()) or type(e).__name__
        if "Profile is not ros2" in why:
            why = "an MCAP file, but not a ROS 2 one (its profile is not ros2: Foxglove's own, say)"
        raise ValueError(f"{path}: not a readable rosbag2 ({why})") from None
    return reader


def _first(reader, connections, count: int = 1) -> list:
    """The first ``count`` messages of the connections, decoded (undecodable ones left out)."""
    found = []
    if not connections:
        return found
    for connection, _, raw in reader.messages(connections=connections):
        try:
            found.append((connection, reader.deserialize(raw, connection.msgtype)))
        except Exception:  # noqa: BLE001, S112 - the replay says it when it reads the message
            continue
        if len(found) >= count:
            break
    return found


def _topics_named(reader) -> str:
    return ", ".join(f"{c.topic} ({c.msgtype})" for c in sorted(reader.connections, key=lambda c: c.topic)) or \
        "no topics"


def _open_bag(path: Path, scan_topic: str | None, odom_topic: str | None) -> SensorLog:
    reader = _bag_reader(path)
    try:
        return _survey_bag(path, reader, scan_topic, odom_topic)
    finally:
        reader.close()


def _survey_bag(path: Path, reader, scan_topic: str | None, odom_topic: str | None) -> SensorLog:
    types = {c.topic: c.msgtype for c in reader.connections}
    scans = sorted(t for t, m in types.items() if m == LASER_SCAN)
    if scan_topic is not None:
        if types.get(scan_topic) != LASER_SCAN:
            what = f"is {types[scan_topic]}" if scan_topic in types else "is not in it"
            raise ValueError(f"{path}: the scan topic {scan_topic} {what}; the bag has {_topics_named(reader)}")
    elif len(scans) == 1:
        scan_topic = scans[0]
    elif "/scan" in scans:
        scan_topic = "/scan"
    elif scans:
        raise ValueError(f"{path}: several LaserScan topics ({', '.join(scans)}): choose one with --scan-topic")
    else:
        raise ValueError(f"{path}: no {LASER_SCAN} topic to replay; the bag has {_topics_named(reader)}")
    odometries = sorted(t for t, m in types.items() if m == ODOMETRY)
    if odom_topic is not None and types.get(odom_topic) != ODOMETRY:
        what = f"is {types[odom_topic]}" if odom_topic in types else "is not in it"
        raise ValueError(f"{path}: the odometry topic {odom_topic} {what}; the bag has {_topics_named(reader)}")
    if odom_topic is None:
        odom_topic = "/odom" if "/odom" in odometries else (odometries[0] if len(odometries) == 1 else None)
    by_topic = lambda topic: [c for c in reader.connections if c.topic == topic]  # noqa: E731
    scan_conns = by_topic(scan_topic)
    notes = [f"scans on {scan_topic} ({sum(c.msgcount for c in scan_conns)})"]
    first_scan = _first(reader, scan_conns)
    scan_frame = _frame(first_scan[0][1].header.frame_id) if first_scan else ""
    tf_conns = [c for c in reader.connections if c.topic == "/tf" and c.msgtype == TF]
    static_conns = [c for c in reader.connections if c.topic == "/tf_static" and c.msgtype == TF]
    moving = [transform for _, m in _first(reader, tf_conns, TF_SURVEY) for transform in m.transforms]
    odom_conns = by_topic(odom_topic) if odom_topic else []
    if odom_conns:
        first_odom = _first(reader, odom_conns)
        base = _frame(first_odom[0][1].child_frame_id) if first_odom else "base_footprint"
        odom_frame = None
        notes.append(f"odometry on {odom_topic} ({sum(c.msgcount for c in odom_conns)}, {base or '?'})")
    else:
        pairs = {(_frame(tr.header.frame_id), _frame(tr.child_frame_id)) for tr in moving}
        odom_frame, base = next(((p, c) for c in BASE_FRAMES for p in ("odom",) if (p, c) in pairs), (None, None))
        if base is None:
            raise ValueError(f"{path}: no odometry: no {ODOMETRY} topic and no odom -> base_footprint (or base_link) "
                             f"transform on /tf; the bag has {_topics_named(reader)}")
        notes.append(f"odometry from /tf {odom_frame} -> {base}")
    edges = {}
    for _, m in _first(reader, static_conns, 10 ** 6):
        for tr in m.transforms:
            edges[(_frame(tr.header.frame_id), _frame(tr.child_frame_id))] = _matrix(tr.transform)
    static_edges = len(edges)
    for tr in moving:  # a joint published on /tf only, at its first value (never odom's or map's)
        key = (_frame(tr.header.frame_id), _frame(tr.child_frame_id))
        if key not in edges and not {"odom", "map"} & set(key):
            edges[key] = _matrix(tr.transform)
    mount, source, mirrored = None, "", False
    if scan_frame and base and scan_frame == base:
        mount, source = (0.0, 0.0, 0.0), f"the scans are in the robot's frame {base}"
    elif scan_frame and base:
        chain = _chain(edges, base, scan_frame)
        if chain is None:
            source = (f"no transform from {base} to the scan's frame {scan_frame} on /tf_static "
                      f"({static_edges} transforms there)")
        else:
            mount, mirrored, tilted = _planar(chain)
            source = f"/tf_static {base} -> {scan_frame}" + (" (upside down: the scans mirrored)" if mirrored else "")
            if tilted:
                source += " (tilted more than 25 degrees: taken as level)"
    else:
        source = "no scan message names the scan's frame"

    def read(problems: Problems) -> Iterator[tuple[object, dict]]:
        bag = _bag_reader(path)
        try:
            scan_ids = {c.id for c in bag.connections if c.topic == scan_topic}
            wanted = [c for c in bag.connections if c.id in scan_ids or
                      (c.topic == odom_topic if odom_conns else (c.topic == "/tf" and c.msgtype == TF))]
            counters: Counter[str] = Counter()
            for connection, bag_time, raw in bag.messages(connections=wanted):
                counters[connection.topic] += 1
                place = f"{connection.topic} message {counters[connection.topic]}"
                try:
                    message = bag.deserialize(raw, connection.msgtype)
                except Exception as e:  # noqa: BLE001 - any decoding failure is a bad message
                    problems.report(place, f"skipped: does not decode as {connection.msgtype} ({type(e).__name__})",
                                    "malformed messages")
                    continue
                if connection.id in scan_ids:
                    yield place, _scan_event(message, bag_time, mirrored)
                elif odom_conns:
                    event = _odom_event(message.pose.pose, _seconds(message.header.stamp) or bag_time * 1e-9)
                    if event is None:
                        problems.report(place, "skipped: odometry with a pose that is not finite", "malformed messages")
                    else:
                        yield place, event
                else:
                    for tr in message.transforms:
                        if (_frame(tr.header.frame_id), _frame(tr.child_frame_id)) == (odom_frame, base):
                            t = _seconds(tr.header.stamp) or bag_time * 1e-9
                            event = _odom_event(tr.transform, t, translation="translation", rotation="rotation")
                            if event is None:
                                problems.report(place, "skipped: an odom transform that is not finite",
                                                "malformed messages")
                            else:
                                yield place, event
        finally:
            bag.close()

    return SensorLog(path, "rosbag2", mount, source, notes, read, _interpolate=True)


def _scan_event(message, bag_time: int, mirrored: bool) -> dict:
    t = _seconds(message.header.stamp) or bag_time * 1e-9
    start, step = float(message.angle_min), float(message.angle_increment)
    if mirrored:
        start, step = -start, -step
    scan = {"angle_min": start, "angle_max": start + step * max(len(message.ranges) - 1, 0), "angle_increment": step,
            "range_min": float(message.range_min), "range_max": float(message.range_max),
            "ranges": np.asarray(message.ranges, float), "time": t}
    return {"t": t, "scan": scan}


def _odom_event(pose, t: float, translation: str = "position", rotation: str = "orientation") -> dict | None:
    from planner_service.ros2.messages import planar_pose

    planar = planar_pose(getattr(pose, translation), getattr(pose, rotation))
    if planar is None or not math.isfinite(t):
        return None
    return {"t": t, "odom": {"x": planar[0], "y": planar[1], "yaw": planar[2]}}


def _matrix(transform) -> np.ndarray:
    """A geometry_msgs/Transform as a 4 x 4 matrix."""
    q = transform.rotation
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    norm = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    t = transform.translation
    m[:3, 3] = [float(t.x), float(t.y), float(t.z)]
    return m


def _chain(edges: dict[tuple[str, str], np.ndarray], start: str, goal: str) -> np.ndarray | None:
    """The transform from ``start`` to ``goal`` through the tree of ``edges`` (either way along each)."""
    links: dict[str, list[tuple[str, np.ndarray]]] = {}
    for (parent, child), m in edges.items():
        links.setdefault(parent, []).append((child, m))
        links.setdefault(child, []).append((parent, np.linalg.inv(m)))
    seen, frontier = {start}, [(start, np.eye(4))]
    while frontier:
        frame, m = frontier.pop()
        if frame == goal:
            return m
        for other, step in links.get(frame, []):
            if other not in seen:
                seen.add(other)
                frontier.append((other, m @ step))
    return None


def _planar(m: np.ndarray) -> tuple[tuple[float, float, float], bool, bool]:
    """(x, y, yaw) of a 3D transform, whether it is upside down, and whether it is tilted."""
    yaw = math.atan2(m[1, 0], m[0, 0])
    up = m[2, 2]
    return (round(float(m[0, 3]), 6), round(float(m[1, 3]), 6), round(yaw, 6)), bool(up < 0), bool(abs(up) < 0.9)


# ------------------------------------------------------------------------------------- stages


def _checked_scans(items: Iterable[tuple[object, dict]], problems: Problems) -> Iterator[tuple[object, dict]]:
    """Scans with NaN or negative ranges get them as no return (inf); a scan with a zero angle increment is skipped."""
    for place, event in items:
        scan = event.get("scan")
        if isinstance(scan, dict):
            increment = scan.get("angle_increment")
            if isinstance(increment, (int, float)) and not isinstance(increment, bool) and increment == 0:
                problems.report(place, "skipped: a scan with angle_increment 0 (its beams have no directions)",
                                "scans with a zero angle increment")
                continue
            try:
                ranges = np.asarray(scan.get("ranges"), float)
            except (TypeError, ValueError):
                ranges = None  # the SLAM says what is wrong with it
            if ranges is not None and ranges.ndim == 1:
                with np.errstate(invalid="ignore"):
                    bad = np.isnan(ranges) | (ranges < 0)
                if bad.any():
                    problems.report(place, f"{int(bad.sum())} NaN or negative ranges taken as no return",
                                    "scans with NaN or negative ranges")
                    ranges = ranges.copy()
                    ranges[bad] = math.inf
                    event = {**event, "scan": {**scan, "ranges": ranges}}
        yield place, event


def _in_time_order(items: Iterable[tuple[object, dict]], problems: Problems,
                   window: float = REORDER_WINDOW) -> Iterator[tuple[object, dict]]:
    """The events in time order: an event up to ``window`` seconds older than the one before it is
    put back in its place; one older than that, or older than an event already given, is skipped
    as time going backwards. (A single event far in the future costs the next one, not the rest.)"""
    heap: list[tuple[float, int, object, dict]] = []
    given = before = -math.inf
    for order, (place, event) in enumerate(items):
        t = float(event["t"])
        if not math.isfinite(t):
            problems.report(place, f"skipped: its time is {t}", "malformed lines")
            continue
        previous, before = before, t
        if t < given or t < previous - window:
            problems.report(place, f"skipped: time goes backwards ({t:.6f} s, after {max(given, previous):.6f} s)",
                            "messages back in time")
            continue
        heapq.heappush(heap, (t, order, place, event))
        while heap and heap[0][0] < t - window:
            given, _, p, e = heapq.heappop(heap)
            yield p, e
    while heap:
        given, _, p, e = heapq.heappop(heap)
        yield p, e


def _scan_poses(items: Iterable[tuple[object, dict]]) -> Iterator[tuple[object, dict]]:
    """Time-ordered events with each scan given the odometry interpolated to its time as its
    ``pose`` (when odometry brackets it within ``MAX_INTERPOLATION_GAP``)."""
    before: tuple[float, np.ndarray] | None = None
    held: list[tuple[object, dict]] = []
    for place, event in items:
        if "odom" not in event:
            if held or "scan" in event:
                held.append((place, event))
            else:
                yield place, event
            continue
        t = float(event["t"])
        o = event["odom"]
        pose = np.array([o["x"], o["y"], o["yaw"]], float)
        for p, e in held:
            if "scan" in e and before is not None and t - before[0] <= MAX_INTERPOLATION_GAP:
                e = {**e, "scan": {**e["scan"], "pose": _interpolate(before, (t, pose), float(e["t"]))}}
            yield p, e
        held = []
        before = (t, pose)
        yield place, event
    yield from held


def _interpolate(a: tuple[float, np.ndarray], b: tuple[float, np.ndarray], t: float) -> list[float]:
    (ta, pa), (tb, pb) = a, b
    s = 0.0 if tb <= ta else min(max((t - ta) / (tb - ta), 0.0), 1.0)
    return [float(pa[0] + s * (pb[0] - pa[0])), float(pa[1] + s * (pb[1] - pa[1])),
            float(wrap(pa[2] + s * wrap(pb[2] - pa[2])))]


def counted(events: Iterable[dict], counts: Counter[str]) -> Iterator[dict]:
    """The events, counting each kind (odom, scan, truth) as it passes."""
    for event in events:
        counts[next((k for k in ("scan", "odom", "truth") if k in event), "other")] += 1
        yield event


__all__ = ["MAX_WARNINGS", "REORDER_WINDOW", "SICK_NO_RETURN", "SensorLog", "counted", "open_log"]
