"""The street map: OpenStreetMap roads or Lanelet2 lanes read once, served as local metric tiles.

``open_map(path)`` opens an OSM file, a Lanelet2 HD map or a road index as a
:class:`RoadSource`; ``source.tile(lat, lon, radius_m)`` gives the :class:`MapTile`
around a pose.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from .. import lazy
from ..errors import MapError

if TYPE_CHECKING:
    from .config import RoadConfig
    from .index import IndexRoadSource, write_index
    from .source import FileRoadSource, LaneletRoadSource, OsmRoadSource, RoadSource
    from .stats import MapStats
    from .tile import MapTile, RoadSegments

SQLITE_MAGIC = b"SQLite format 3\x00"
#: What a map file is read as: recognised from its content, or said explicitly.
MAP_FORMATS = ("auto", "osm", "lanelet2")
_FORMAT_NAMES = {"osm": "an OpenStreetMap file", "lanelet2": "a Lanelet2 map"}

__all__ = [
    "open_map",
    "MAP_FORMATS",
    "RoadSource",
    "FileRoadSource",
    "OsmRoadSource",
    "LaneletRoadSource",
    "IndexRoadSource",
    "RoadConfig",
    "MapStats",
    "MapTile",
    "RoadSegments",
    "write_index",
]

__getattr__ = lazy.exports(
    __name__,
    {
        "RoadConfig": ".config",
        "IndexRoadSource": ".index",
        "write_index": ".index",
        "FileRoadSource": ".source",
        "LaneletRoadSource": ".source",
        "OsmRoadSource": ".source",
        "RoadSource": ".source",
        "MapStats": ".stats",
        "MapTile": ".tile",
        "RoadSegments": ".tile",
    },
)


def open_map(path: str | Path, config: RoadConfig | None = None, map_format: str = "auto") -> RoadSource:
    """Open an OSM file (``.osm``, ``.osm.pbf``, ``.osm.gz``, ``.osm.bz2``), a Lanelet2 map (``.osm``) or a road index.

    ``config`` is the road configuration (default: ``config/roads.yaml``). An
    index carries the configuration it was built with; a different one is an
    error. A file is recognised as an index by SQLite's header, whatever its name;
    an ``.osm`` file as a Lanelet2 map by a ``type=lanelet`` relation, unless
    ``map_format`` says which it is (``osm`` reads a Lanelet2 file's ways as OSM
    roads, which it has none of; an index must be of the format said).
    Raises :class:`~mapval_ros.errors.MapError` for a missing, unreadable,
    truncated, empty or roadless file, a directory, an index of another schema
    version, and a Lanelet2 map without the ``lanelet2`` package.
    """
    from .index import IndexRoadSource
    from .lanelet_reader import is_lanelet2_map
    from .osm_reader import OSM_SUFFIXES, is_osm_path, require_file
    from .source import LaneletRoadSource, OsmRoadSource

    if map_format not in MAP_FORMATS:
        raise MapError(f"map format {map_format!r}: expected one of {', '.join(MAP_FORMATS)}")
    path = Path(path)
    require_file(path)
    try:
        with path.open("rb") as f:
            head = f.read(len(SQLITE_MAGIC))
    except OSError as exc:
        raise MapError(f"{path}: cannot read: {exc}") from exc
    if head == SQLITE_MAGIC or path.suffix.lower() in (".sqlite", ".db"):
        index = IndexRoadSource(path, config)
        built_from = "lanelet2" if index.stats.road_lanelets else "osm"
        if map_format not in ("auto", built_from):
            index.close()
            raise MapError(
                f"{path}: a road index built from {_FORMAT_NAMES[built_from]}, not {_FORMAT_NAMES[map_format]}"
            )
        return index
    if map_format == "lanelet2" or (map_format == "auto" and is_lanelet2_map(path)):
        return LaneletRoadSource.load(path, config)
    if is_osm_path(path):
        return OsmRoadSource.load(path, config)
    raise MapError(f"{path}: unknown map format (expected {', '.join(OSM_SUFFIXES)} or a .sqlite road index)")
