"""``RoadSource``: a map that serves tiles, opened from an OSM file, a Lanelet2 map or a road index by :func:`open_map`.

A source is immutable after opening, so :meth:`RoadSource.tile` may be called
from any thread (the node loads the next tile in a background thread). A file
source holds the parsed arrays in memory and never reads the file again; an index
source asks SQLite's R*Tree for the candidates of each tile.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..geo import grow_box
from .config import RoadConfig
from .lanelet_reader import read_lanelet2
from .osm_reader import ReadCounts, read_osm
from .roads import RoadArrays, build_tile
from .stats import MapStats, compute_stats
from .tile import MapTile

MAX_TILE_RADIUS_M = 20_000.0


class RoadSource(ABC):
    """Roads of one map; ``tile(lat, lon, radius_m)`` cuts a :class:`MapTile` from it."""

    def __init__(self, path: Path, config: RoadConfig, stats: MapStats, max_width: float) -> None:
        self.path = path
        self.config = config
        self.stats = stats
        self.max_width = max_width

    @property
    def bbox(self) -> tuple[float, float, float, float]:
        """(min_lon, min_lat, max_lon, max_lat) of all road geometry."""
        return self.stats.bbox

    def tile(self, lat: float, lon: float, radius_m: float) -> MapTile:
        """The roads whose area comes within ``radius_m`` of (lat, lon), in a frame centred there."""
        if not (math.isfinite(lat) and math.isfinite(lon)) or abs(lat) > 85.0 or abs(lon) > 180.0:
            raise ConfigError(f"tile centre out of range: lat {lat}, lon {lon}")
        if not (0.0 < radius_m <= MAX_TILE_RADIUS_M):
            raise ConfigError(f"tile radius must be in (0, {MAX_TILE_RADIUS_M:.0f}] m, got {radius_m}")
        box = grow_box((lon, lat, lon, lat), radius_m + 0.5 * self.max_width)
        return build_tile(self.candidates(box), lat, lon, radius_m)

    @abstractmethod
    def candidates(self, box: tuple[float, float, float, float]) -> RoadArrays:
        """Pieces and areas whose bounding box meets ``box`` (lon/lat), in their stored order."""

    def close(self) -> None:  # noqa: B027 - optional hook: a file source holds nothing open, so not abstract
        """Release what the source holds open (nothing for a file source)."""

    def __enter__(self) -> RoadSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({str(self.path)!r}, {self.stats.road_pieces} pieces, {self.stats.road_areas} areas)"
        )


class FileRoadSource(RoadSource):
    """A map parsed once from a file by the subclass's reader; tiles are cut from the in-memory arrays."""

    #: ``MapStats.format`` of the maps this source reads.
    FORMAT = ""

    def __init__(self, path: Path, config: RoadConfig, roads: RoadArrays, stats: MapStats) -> None:
        super().__init__(path, config, stats, roads.max_width)
        self.roads = roads
        self.piece_boxes = roads.piece_bbox()
        self.area_boxes = roads.area_bbox()

    @staticmethod
    @abstractmethod
    def read(path: Path, config: RoadConfig) -> tuple[RoadArrays, ReadCounts]:
        """The file's road arrays and what the reader counted."""

    @classmethod
    def load(cls, path: str | Path, config: RoadConfig | None = None) -> FileRoadSource:
        path = Path(path)
        config = config or RoadConfig.default()
        roads, counts = cls.read(path, config)
        return cls(path, config, roads, compute_stats(roads, counts, str(path), cls.FORMAT))

    def candidates(self, box: tuple[float, float, float, float]) -> RoadArrays:
        return self.roads.subset(_meets(self.piece_boxes, box), _meets(self.area_boxes, box))


class OsmRoadSource(FileRoadSource):
    """The roads of an OpenStreetMap file (:mod:`.osm_reader`)."""

    FORMAT = "osm"
    read = staticmethod(read_osm)


class LaneletRoadSource(FileRoadSource):
    """The drivable lanelets of a Lanelet2 HD map (:mod:`.lanelet_reader`)."""

    FORMAT = "lanelet2"
    read = staticmethod(read_lanelet2)


def _meets(bboxes: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
    min_lon, min_lat, max_lon, max_lat = box
    return np.flatnonzero(
        (bboxes[:, 2] >= min_lon) & (bboxes[:, 0] <= max_lon) & (bboxes[:, 3] >= min_lat) & (bboxes[:, 1] <= max_lat)
    )
