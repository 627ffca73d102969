"""Where maps are found: the bundled maps/ folder, a folder given with --maps, or a YAML path."""

from __future__ import annotations

import os
from pathlib import Path

from planner_service.planning.maps import OccupancyMap, load_map
from planner_service.protocol.errors import ErrorCode, PlanningError

BUNDLED_MAPS = Path(__file__).resolve().parents[2] / "maps"


def default_maps_dir() -> Path:
    return Path(os.environ.get("PLANNER_MAPS", BUNDLED_MAPS))


def resolve_map(name_or_path: str, maps_dir: str | os.PathLike | None = None) -> OccupancyMap:
    """A map by name (``<maps_dir>/<name>.yaml``) or by the path of its YAML file."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or candidate.is_file():
        if not candidate.is_file():
            raise PlanningError(ErrorCode.UNKNOWN_MAP, f"no map file {candidate}")
        return load_map(candidate)
    folder = Path(maps_dir) if maps_dir else default_maps_dir()
    path = folder / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in folder.glob("*.yaml"))
        raise PlanningError(ErrorCode.UNKNOWN_MAP, f"no map named {name_or_path!r} in {folder} "
                                                   f"(there: {', '.join(known) or 'none'})")
    return load_map(path)
