"""Pictures: the map, the planner's tree, the path, start and goal, as a PNG."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from planner_service.planning.maps import FREE, OCCUPIED, OccupancyMap

MAP_COLOURS = {FREE: (1.0, 1.0, 1.0), OCCUPIED: (0.15, 0.15, 0.15)}
UNKNOWN_COLOUR = (0.78, 0.78, 0.8)


def map_rgb(occupancy_map: OccupancyMap) -> np.ndarray:
    rgb = np.empty(occupancy_map.cells.shape + (3,))
    rgb[:] = UNKNOWN_COLOUR
    for value, colour in MAP_COLOURS.items():
        rgb[occupancy_map.cells == value] = colour
    return rgb


def draw_map(ax, occupancy_map: OccupancyMap, view: Sequence[float] | None = None) -> None:
    """The map in world coordinates (row 0 at the top), optionally zoomed to ``view``."""
    xmin, ymin, xmax, ymax = occupancy_map.bounds
    ax.imshow(map_rgb(occupancy_map), extent=(xmin, xmax, ymin, ymax), origin="upper",
              interpolation="nearest")
    if view is not None:
        ax.set_xlim(view[0], view[2])
        ax.set_ylim(view[1], view[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def figure(columns: int = 1, size: float = 7.0):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, columns, figsize=(size * columns, size), squeeze=False)
    return fig, list(axes[0])


def new_axes(occupancy_map: OccupancyMap, view: Sequence[float] | None = None, size: float = 7.0):
    fig, (ax,) = figure(1, size)
    draw_map(ax, occupancy_map, view)
    return fig, ax


def draw_pose(ax, x: float, y: float, yaw: float | None, colour: str, label: str, radius: float) -> None:
    from matplotlib.patches import Circle

    ax.add_patch(Circle((x, y), max(radius, 0.02), facecolor=colour, edgecolor="black", alpha=0.6,
                        zorder=5, label=label))
    if yaw is not None:
        length = max(3 * radius, 0.15)
        ax.annotate("", xy=(x + length * math.cos(yaw), y + length * math.sin(yaw)), xytext=(x, y),
                    arrowprops={"arrowstyle": "->", "color": colour, "lw": 2}, zorder=6)


def plot_plan(path_png: str, occupancy_map: OccupancyMap, request, reply: dict | None,
              tree_edges: np.ndarray | None = None, error: str | None = None) -> None:
    """Draw one plan (or the failed attempt) and write it to ``path_png``."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle

    field = occupancy_map.clearance(request.unknown_is_free)
    margin = 0.3
    fb = field.free_bounds
    fig, ax = new_axes(occupancy_map, (fb[0] - margin, fb[1] - margin, fb[2] + margin, fb[3] + margin))
    if tree_edges is not None and len(tree_edges):
        ax.add_collection(LineCollection(tree_edges, colors="tab:blue", linewidths=0.4, alpha=0.35,
                                         label=f"tree ({len(tree_edges)} edges)"))
    title = f"{request.planner} / {request.motion} on {occupancy_map.name}"
    if reply is not None:
        path = reply.path
        ax.plot(path[:, 0], path[:, 1], "-", color="tab:orange", lw=2.2, zorder=4,
                label=f"path {reply.length:.2f} m ({reply.status})")
        title += f"\n{reply.length:.2f} m in {reply.planning_time:.3f} s"
    if error:
        title += f"\n{error}"
    r = request.robot_radius
    draw_pose(ax, request.start[0], request.start[1], request.start[2], "tab:green", "start", r)
    draw_pose(ax, request.goal[0], request.goal[1], request.goal_yaw, "tab:red", "goal", r)
    ax.add_patch(Circle(request.goal[:2], request.goal_tolerance, fill=False, ls="--", color="tab:red"))
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    fig.tight_layout()
    fig.savefig(path_png, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)


def plot_slam_paths(path_png: str, built: OccupancyMap, truth: OccupancyMap, paths: dict[str, np.ndarray],
                    title: str, view: Sequence[float] | None = None) -> None:
    """The map SLAM built and the true map side by side, with the true, odometry and SLAM paths
    (``paths``: label -> (N, >=2) positions, drawn in order) on both."""
    import matplotlib.pyplot as plt

    colours = {"true": "tab:green", "odometry": "tab:red", "SLAM": "tab:blue"}
    fig, axes = figure(2, 6.0)
    for ax, m, name in zip(axes, (built, truth), ("map built by SLAM", "true map")):
        draw_map(ax, m, view)
        for label, xy in paths.items():
            xy = np.asarray(xy)
            if len(xy):
                true = label.startswith("true")  # wide and pale underneath, so SLAM on top of it shows
                ax.plot(xy[:, 0], xy[:, 1], "-", lw=4 if true else 1.4, alpha=0.45 if true else 1.0,
                        color=colours.get(label.split()[0]), label=label)
        ax.set_title(name)
        ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    fig.savefig(path_png, dpi=100)
    plt.close(fig)
