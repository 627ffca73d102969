"""The limits that protect the service, in one place (each one is written in PROTOCOL.md, "Limits").

Every input that crosses one is refused with ``invalid_map`` or ``invalid_request`` and a message
that names the limit, *before* the work or the memory it would cost: image sizes are read from
the file's header before decoding, grid sizes before converting, path lengths before walking.
"""

from __future__ import annotations

# Maps
MAX_MAP_CELLS = 16_000_000  # cells of one map (about 200 m x 200 m at 5 cm)
MAX_FIELD_CELLS = 16_000_000  # sub-cells of one clearance field, border included (a big map gets
#                               coarser sub-cells: a 2000 x 2000 map keeps its 5 cm cells, 16 MB)
MIN_RESOLUTION, MAX_RESOLUTION = 0.001, 10.0  # metres per cell
MAX_MAP_EXTENT = 1e6  # metres: |origin| and origin + size stay within this
MAX_YAML_BYTES = 64 * 1024  # a map_server YAML is a few hundred bytes
MAX_UPLOAD_BYTES = 64 * 1024 * 1024  # one upload's JSON (a 4000 x 4000 grid is about 40 MB)
MAX_UPLOADED_MAPS_MEMORY = 2 * 1024**3  # bytes the uploaded maps' cells and values may hold (serve --maps-memory)
MAX_STORE_BYTES = 4 * 1024**3  # bytes the map store may take on disk (serve --store-limit)

# Requests
MAX_REQUEST_BYTES = 1_000_000  # plan requests
MAX_VALIDATE_BYTES = 16 * 1024 * 1024  # validate requests
MAX_JSON_DEPTH = 1024  # nesting of any JSON payload (orjson's own limit)
MAX_WAYPOINTS = 200_000  # waypoints of one plan reply (length / waypoint_spacing)
MAX_VALIDATE_WAYPOINTS = 100_000  # waypoints of one validate request
MAX_PREVIOUS_PATH = 20_000  # waypoints of a plan request's previous_path (a 1 km path at 5 cm)
MAX_VALIDATE_CHECKS = 20_000_000  # points a validate request may make the service check
SIMPLIFY_MAX_TIME = 0.5  # seconds a plan may spend simplifying its path, beyond its time_limit
MAX_UPLOADS_PER_SECOND = 5  # per map name (a mapper uploads about once a second)
GOAL_TOLERANCE_MAP_FRACTION = 0.1  # goal_tolerance <= this x the map's diagonal
MIN_TURNING_RADIUS = 0.001  # metres; below it, use holonomic motion (a robot that turns in place)


def size_text(n: float) -> str:
    """A size in bytes for a message: 14.1 KiB, 3.2 MiB, 1.5 GiB."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n:.0f} bytes"
