"""``map_repair.png``: the map before and after the repair over the drive's area, with the frames' BEV footprints."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import shapely
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import PathPatch
from matplotlib.path import Path as MplPath

from ..geo import LocalFrame
from ..validation.bev import BevGrid
from .plots import save
from .repair_edits import WayChange, changed_ways
from .repair_fit import FrameCells, Ways
from .repair_solve import JointFit


def _roads(ways: Ways, offset: np.ndarray, width: np.ndarray) -> shapely.Geometry:
    lines = shapely.linestrings(np.stack(ways.moved(offset), axis=1))
    return shapely.union_all(shapely.buffer(lines, 0.5 * width[ways.way], cap_style="round"))


def _fill(ax: Axes, area: shapely.Geometry, **style: object) -> None:
    """Fill a (multi)polygon with its holes (a block inside a ring of streets is not road)."""
    rings = [
        MplPath(np.asarray(ring.coords)[:, :2], closed=True)
        for polygon in getattr(area, "geoms", [area])
        if polygon.geom_type == "Polygon" and not polygon.is_empty
        for ring in (polygon.exterior, *polygon.interiors)
    ]
    if rings:
        # Not add_patch: its data limits walk every curve of the roads (half the figure's CPU), and draw_repair sets
        # the limits itself.
        ax.add_artist(PathPatch(MplPath.make_compound_path(*rings), **style))


def _footprints(ax: Axes, poses: np.ndarray, grid: BevGrid) -> None:
    """The frames' BEV footprints at ``poses``: one collection (an artist a frame cost a few ms a frame), drawn as
    the patches were (their joins and caps), and not in the data limits (draw_repair sets them)."""
    corners = grid.corners()
    c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
    px = poses[:, 0:1] + c * corners[None, :, 0] - s * corners[None, :, 1]
    py = poses[:, 1:2] + s * corners[None, :, 0] + c * corners[None, :, 1]
    outlines = PolyCollection(
        list(np.stack([px, py], axis=2)),
        facecolors="none",
        edgecolors="tab:blue",
        linewidths=0.4,
        alpha=0.5,
        joinstyle="miter",
        capstyle="butt",
    )
    ax.add_collection(outlines, autolim=False)
    ax.plot(poses[:, 0], poses[:, 1], ".", color="tab:blue", markersize=2)


def _changes(ax: Axes, drive: LocalFrame, ways: Ways, fit: JointFit, changes: list[WayChange]) -> None:
    """The changed ways' repaired roads in orange, the added ways in green."""
    changed = changed_ways(ways, fit.ways)
    if len(changed):
        mask = np.isin(ways.way, changed)
        sub = replace(
            ways,
            start=ways.start[mask],
            end=ways.end[mask],
            way=ways.way[mask],
            piece_start=ways.piece_start[mask],
            piece_end=ways.piece_end[mask],
        )
        area = _roads(sub, fit.ways.applied_offset, fit.ways.width)
        _fill(ax, area, facecolor="tab:orange", edgecolor="none", alpha=0.6)
    for change in changes:
        if change.change == "added" and len(change.lonlat) >= 2:
            x, y = drive.to_local(change.lonlat[:, 1], change.lonlat[:, 0])
            line = shapely.buffer(shapely.linestrings(np.column_stack([x, y])), 0.5 * change.width_after_m)
            _fill(ax, line, facecolor="tab:green", edgecolor="none", alpha=0.8)


def draw_repair(
    drive: LocalFrame,
    ways: Ways,
    fit: JointFit,
    changes: list[WayChange],
    cells: list[FrameCells],
    grid: BevGrid,
    path: Path,
) -> Path:
    """Two panels over the frames' extent: the given map, and the repaired one (changed ways in orange, added
    ways in green), the frames' BEV footprints at their fitted poses on both."""
    fig = Figure(figsize=(12, 6))
    before, after = fig.subplots(1, 2, sharex=True, sharey=True)
    _fill(before, _roads(ways, np.zeros(len(ways.ids)), ways.width), facecolor="0.6", edgecolor="none")
    _fill(after, _roads(ways, fit.ways.applied_offset, fit.ways.width), facecolor="0.6", edgecolor="none")
    _changes(after, drive, ways, fit, changes)
    start = np.array([c.pose for c in cells]).reshape(-1, 3)
    _footprints(before, start, grid)
    _footprints(after, fit.poses, grid)
    pad = grid.reach_m
    for ax, title in (
        (before, "given map, poses of the correction"),
        (after, "repaired map (orange: changed, green: added), fitted poses"),
    ):
        ax.set_aspect("equal")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("east (m)")
        if len(start):
            ax.set_xlim(start[:, 0].min() - pad, start[:, 0].max() + pad)
            ax.set_ylim(start[:, 1].min() - pad, start[:, 1].max() + pad)
    before.set_ylabel("north (m)")
    fig.suptitle(f"map repair: {len(changes)} ways changed or added, from {len(cells)} frames", fontsize=10)
    fig.tight_layout()
    return save(fig, path)
