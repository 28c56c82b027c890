"""The street map: OpenStreetMap roads read once, served as local metric tiles.

``open_map(path)`` opens an OSM file or a road index as a :class:`RoadSource`;
``source.tile(lat, lon, radius_m)`` gives the :class:`MapTile` around a pose.
"""
from __future__ import annotations

from pathlib import Path

from ..errors import MapError
from .config import RoadConfig
from .index import IndexRoadSource, write_index
from .osm_reader import OSM_SUFFIXES, is_osm_path, require_file
from .source import OsmRoadSource, RoadSource
from .stats import MapStats
from .tile import MapTile, RoadSegments

SQLITE_MAGIC = b"SQLite format 3\x00"

__all__ = ["open_map", "RoadSource", "OsmRoadSource", "IndexRoadSource", "RoadConfig", "MapStats", "MapTile",
           "RoadSegments", "write_index"]


def open_map(path: str | Path, config: RoadConfig | None = None) -> RoadSource:
    """Open an OSM file (``.osm``, ``.osm.pbf``, ``.osm.gz``, ``.osm.bz2``) or a road index made by ``mapval map index``.

    ``config`` is the road configuration (default: ``config/roads.yaml``). An
    index carries the configuration it was built with; a different one is an
    error. A file is recognised as an index by SQLite's header, whatever its name.
    Raises :class:`~mapval_ros.errors.MapError` for a missing, unreadable,
    truncated, empty or roadless file, a directory, and an index of another
    schema version.
    """
    path = Path(path)
    require_file(path)
    try:
        with path.open("rb") as f:
            head = f.read(len(SQLITE_MAGIC))
    except OSError as exc:
        raise MapError(f"{path}: cannot read: {exc}") from exc
    if head == SQLITE_MAGIC or path.suffix.lower() in (".sqlite", ".db"):
        return IndexRoadSource(path, config)
    if is_osm_path(path):
        return OsmRoadSource.load(path, config)
    raise MapError(f"{path}: unknown map format (expected {', '.join(OSM_SUFFIXES)} or a .sqlite road index)")
