"""The world of a generated drive way by way: what :func:`~.generate.world_tile` drew, for benches and tests.

A drive made with a :class:`~.map_error.MapDistortion` knows its world only as
the frames it rendered; comparing a repaired map with that world needs the
draws again. They come from the same seed in the same order, so this is the
world itself, not an estimate of it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..geo import LocalFrame, grow_box
from ..map import open_map
from ..map.roads import RoadArrays
from .generate import _whole_map_circle
from .map_error import MapDistortion


@dataclass(frozen=True)
class WorldWays:
    """The map's road arrays (every way, the unmapped ones too), the world's, and the ways the map lacks.

    ``shift``, ``world_width`` and ``map_width`` are per way id: the world's lateral shift of the way (m, left of
    its node order +), its width in the world and in the map.
    """

    map_roads: RoadArrays
    world_roads: RoadArrays
    unmapped: frozenset[int]
    shift: dict[int, float]
    world_width: dict[int, float]
    map_width: dict[int, float]


def world_ways(map_path: Path, error: MapDistortion, world_seed: int) -> WorldWays:
    """The world ``mapval synth --map map_path --world-seed world_seed`` with ``error`` drew its frames from."""
    source = open_map(map_path)
    lat0, lon0, radius = _whole_map_circle(source)
    roads = source.candidates(grow_box((lon0, lat0, lon0, lat0), radius + 0.5 * source.max_width))
    frame = LocalFrame(lat0, lon0)
    world, unmapped = error.perturb(roads, frame, np.random.default_rng([world_seed, 1 << 20]))
    mx, my = frame.to_local(roads.lonlat[:, 1], roads.lonlat[:, 0])
    wx, wy = frame.to_local(world.lonlat[:, 1], world.lonlat[:, 0])
    shift, world_width, map_width = {}, {}, {}
    for k in range(len(roads)):
        a = roads.offsets[k]  # the first vertex moved along its segment's left normal by the way's shift
        step = np.array([mx[a + 1] - mx[a], my[a + 1] - my[a]])
        left = np.array([-step[1], step[0]]) / np.hypot(*step)
        way = int(roads.way_id[k])
        shift[way] = float(np.dot([wx[a] - mx[a], wy[a] - my[a]], left))
        world_width[way] = float(world.width[k])
        map_width[way] = float(roads.width[k])
    return WorldWays(roads, world, frozenset(int(w) for w in unmapped), shift, world_width, map_width)
