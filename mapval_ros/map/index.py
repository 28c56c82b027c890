"""The road index: a map's road arrays written once into SQLite, with R*Tree bounding boxes.

A country extract is parsed once (``mapval map index``); afterwards a tile costs an
R*Tree query and the same tile builder as a file source, on the same float64
coordinates (stored as little-endian blobs), so both give the same tile.

Schema (``PRAGMA user_version`` = :data:`SCHEMA_VERSION`): ``meta(key, value)``
with the road configuration, class names, maximum width and the map statistics
as JSON; ``pieces`` (one row per road piece, ``id`` = its position in the source,
1-based; ``surface`` the piece's own surface as WKB in lon/lat, NULL for a buffered
centreline; ``name`` its name) with ``pieces_rtree``; ``areas`` (WKB in lon/lat, ``name``)
with ``areas_rtree``.
"""

from __future__ import annotations

import json
import os
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MapError
from .config import RoadConfig
from .osm_reader import require_file
from .roads import RoadArrays, names_array
from .source import FileRoadSource, RoadSource
from .stats import MapStats

SCHEMA_VERSION = 3
_F8 = np.dtype("<f8")

_SCHEMA = """
CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE pieces(id INTEGER PRIMARY KEY, way_id INTEGER NOT NULL, highway INTEGER NOT NULL,
                    width REAL NOT NULL, width_source INTEGER NOT NULL, joins INTEGER NOT NULL,
                    lonlat BLOB NOT NULL, surface BLOB, name TEXT NOT NULL);
CREATE VIRTUAL TABLE pieces_rtree USING rtree(id, min_lon, max_lon, min_lat, max_lat);
CREATE TABLE areas(id INTEGER PRIMARY KEY, area_id INTEGER NOT NULL, highway INTEGER NOT NULL, wkb BLOB NOT NULL,
                   name TEXT NOT NULL);
CREATE VIRTUAL TABLE areas_rtree USING rtree(id, min_lon, max_lon, min_lat, max_lat);
"""


def write_index(source: FileRoadSource, out: str | Path) -> float:
    """Write ``source``'s roads to a new index at ``out`` (replaced atomically); return the seconds it took."""
    out = Path(out)
    start = time.perf_counter()
    tmp = out.with_name(out.name + ".tmp")
    tmp.unlink(missing_ok=True)
    try:
        con = sqlite3.connect(tmp)
    except sqlite3.Error as exc:
        raise MapError(f"{out}: cannot create the index: {exc}") from exc
    try:
        with con:
            con.executescript(_SCHEMA)
            con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            _insert_meta(con, source)
            _insert_pieces(con, source)
            _insert_areas(con, source)
    except sqlite3.Error as exc:
        con.close()
        tmp.unlink(missing_ok=True)
        raise MapError(f"{out}: cannot write the index: {exc}") from exc
    con.close()
    os.replace(tmp, out)
    return time.perf_counter() - start


def _insert_meta(con: sqlite3.Connection, source: FileRoadSource) -> None:
    """What reading the index needs besides the roads: schema, road config, classes, widest road, statistics."""
    meta = {
        "schema_version": str(SCHEMA_VERSION),
        "config": source.config.to_json(),
        "classes": json.dumps(list(source.roads.classes)),
        "max_width": repr(source.roads.max_width),
        "stats": json.dumps(source.stats.to_dict()),
    }
    con.executemany("INSERT INTO meta VALUES (?, ?)", meta.items())


def _insert_pieces(con: sqlite3.Connection, source: FileRoadSource) -> None:
    """The road pieces (ids from 1), each with its centreline as float64 lon/lat bytes, and their R*Tree."""
    roads = source.roads
    lonlat = roads.lonlat.astype(_F8, copy=False)
    offsets = roads.offsets
    ids = np.arange(1, len(roads) + 1)
    con.executemany(
        "INSERT INTO pieces VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
        (
            (
                int(ids[i]),
                int(roads.way_id[i]),
                int(roads.highway[i]),
                float(roads.width[i]),
                int(roads.width_source[i]),
                int(roads.joins[i]),
                lonlat[offsets[i] : offsets[i + 1]].tobytes(),
                roads.surface_wkb[i],
                roads.name[i],
            )
            for i in range(len(roads))
        ),
    )
    _insert_boxes(con, "pieces_rtree", ids, source.piece_boxes)


def _insert_areas(con: sqlite3.Connection, source: FileRoadSource) -> None:
    """The road areas (``area:highway`` polygons, ids from 1) and their R*Tree."""
    roads = source.roads
    ids = np.arange(1, roads.n_areas + 1)
    con.executemany(
        "INSERT INTO areas VALUES (?, ?, ?, ?, ?)",
        zip(
            ids.tolist(),
            roads.area_id.tolist(),
            roads.area_highway.tolist(),
            roads.area_wkb.tolist(),
            roads.area_name.tolist(),
            strict=True,
        ),
    )
    _insert_boxes(con, "areas_rtree", ids, source.area_boxes)


def _insert_boxes(con: sqlite3.Connection, table: str, ids: np.ndarray, boxes: np.ndarray) -> None:
    """Rows of an R*Tree: each id with its (min_lon, min_lat, max_lon, max_lat) box, in the table's column order."""
    con.executemany(
        f"INSERT INTO {table} VALUES (?, ?, ?, ?, ?)",
        zip(
            ids.tolist(),
            boxes[:, 0].tolist(),
            boxes[:, 2].tolist(),
            boxes[:, 1].tolist(),
            boxes[:, 3].tolist(),
            strict=True,
        ),
    )


class IndexRoadSource(RoadSource):
    """A road index opened read-only; each tile queries the R*Trees (one connection, guarded by a lock)."""

    def __init__(self, path: str | Path, config: RoadConfig | None = None) -> None:
        path = Path(path)
        require_file(path)
        try:
            self._con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, check_same_thread=False)
            version = self._con.execute("PRAGMA user_version").fetchone()[0]
            if version != SCHEMA_VERSION:
                raise MapError(
                    f"{path}: road index schema version {version}, this mapval reads version "
                    f"{SCHEMA_VERSION}: rebuild it with `mapval map index`"
                )
            meta = dict(self._con.execute("SELECT key, value FROM meta").fetchall())
            stored = RoadConfig.from_dict(json.loads(meta["config"]), source=f"{path} (stored config)")
            classes = tuple(json.loads(meta["classes"]))
            stats = MapStats.from_dict(json.loads(meta["stats"]))
            max_width = float(meta["max_width"])
            self._con.execute("SELECT count(*) FROM pieces_rtree WHERE id = 0").fetchone()
        except MapError:
            self._close_quietly()
            raise
        except (sqlite3.Error, KeyError, ValueError, TypeError) as exc:
            self._close_quietly()
            raise MapError(f"{path}: not a readable mapval road index: {exc}") from exc
        if config is not None and config.to_json() != stored.to_json():
            self._close_quietly()
            raise MapError(
                f"{path}: the index was built with a different road configuration; rebuild it "
                "with `mapval map index` and this configuration"
            )
        super().__init__(path, stored, stats, max_width)
        self.stats = MapStats.from_dict({**stats.to_dict(), "source": str(path), "format": "index"})
        self.classes = classes
        self._lock = threading.Lock()

    def _close_quietly(self) -> None:
        con = getattr(self, "_con", None)
        if con is not None:
            con.close()

    def candidates(self, box: tuple[float, float, float, float]) -> RoadArrays:
        min_lon, min_lat, max_lon, max_lat = box
        window = (min_lon, max_lon, min_lat, max_lat)
        try:
            with self._lock:
                pieces = self._con.execute(
                    "SELECT p.way_id, p.highway, p.width, p.width_source, p.joins, p.lonlat, p.surface, p.name "
                    "FROM pieces p JOIN pieces_rtree r ON p.id = r.id WHERE r.max_lon >= ? AND r.min_lon <= ? "
                    "AND r.max_lat >= ? AND r.min_lat <= ? ORDER BY p.id",
                    window,
                ).fetchall()
                areas = self._con.execute(
                    "SELECT a.area_id, a.highway, a.wkb, a.name FROM areas a JOIN areas_rtree r ON a.id = r.id "
                    "WHERE r.max_lon >= ? AND r.min_lon <= ? AND r.max_lat >= ? AND r.min_lat <= ? ORDER BY a.id",
                    window,
                ).fetchall()
        except sqlite3.Error as exc:
            raise MapError(f"{self.path}: road index query failed: {exc}") from exc
        return _arrays(self.classes, pieces, areas)

    def close(self) -> None:
        with self._lock:
            self._con.close()


def _arrays(classes: tuple[str, ...], pieces: list[tuple[Any, ...]], areas: list[tuple[Any, ...]]) -> RoadArrays:
    """Road arrays from the index's rows (sqlite3 rows: untyped tuples)."""
    blobs = [row[5] for row in pieces]
    lengths = np.fromiter((len(b) // 16 for b in blobs), dtype=np.int64, count=len(blobs))
    offsets = np.zeros(len(blobs) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    lonlat = np.frombuffer(b"".join(blobs), dtype=_F8).reshape(-1, 2).astype(np.float64)
    wkb = np.empty(len(areas), dtype=object)
    wkb[:] = [row[2] for row in areas]
    surface = np.empty(len(pieces), dtype=object)
    surface[:] = [row[6] for row in pieces]
    return RoadArrays(
        classes=classes,
        way_id=np.array([r[0] for r in pieces], dtype=np.int64),
        highway=np.array([r[1] for r in pieces], dtype=np.int16),
        width=np.array([r[2] for r in pieces], dtype=np.float64),
        width_source=np.array([r[3] for r in pieces], dtype=np.int8),
        joins=np.array([r[4] for r in pieces], dtype=np.uint8),
        offsets=offsets,
        lonlat=lonlat,
        area_id=np.array([r[0] for r in areas], dtype=np.int64),
        area_highway=np.array([r[1] for r in areas], dtype=np.int16),
        area_wkb=wkb,
        surface_wkb=surface,
        name=names_array([row[7] for row in pieces]),
        area_name=names_array([row[3] for row in areas]),
    )
