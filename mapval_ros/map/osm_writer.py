"""An OSM file copied with edits, in the form JOSM saves its own: what the study's map repair writes.

JOSM's file format (OSM wiki, "JOSM file format") is OSM XML 0.6 with two
additions that JOSM and every other editor read: an object the user changed
carries ``action="modify"``, and a new object has a negative id (its nodes too,
referenced by those ids). A file with edits that a camera inferred should not be
uploaded without review, so the root says ``upload="false"`` (JOSM then warns
before an upload). Objects keep their version, changeset, user and timestamp,
so JOSM can tell the edits apart from the server's versions.

The project's own reader takes such a file through its sorted copy
(:mod:`.osm_rewrite`: negative ids are renumbered above the file's), and
pyosmium reads it directly.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO
from xml.sax.saxutils import quoteattr

import numpy as np
import osmium
from numpy.typing import NDArray

from .osm_rewrite import unreadable


@dataclass(frozen=True)
class NewWay:
    """A way to add: its tags and its vertices (n, 2) in lon/lat degrees (new nodes are made for them)."""

    tags: dict[str, str]
    lonlat: NDArray[np.float64]


def new_way_id(index: int) -> int:
    """The id the ``index``-th added way gets in the written file: -1, -2, ... (JOSM's new objects)."""
    return -(index + 1)


@dataclass
class MapEdits:
    """What to change: node positions (id → lon, lat), tags to set on ways (id → tags), ways to add."""

    moved_nodes: dict[int, tuple[float, float]] = field(default_factory=dict)
    way_tags: dict[int, dict[str, str]] = field(default_factory=dict)
    new_ways: list[NewWay] = field(default_factory=list)


def _attributes(obj: osmium.osm.Node | osmium.osm.Way | osmium.osm.Relation, modified: bool) -> str:
    parts = [f"id={quoteattr(str(obj.id))}"]
    if obj.version > 0:
        parts.append(f"version={quoteattr(str(obj.version))}")
    if obj.timestamp is not None and obj.timestamp.timestamp() > 0:
        parts.append(f"timestamp={quoteattr(obj.timestamp.strftime('%Y-%m-%dT%H:%M:%SZ'))}")
    if obj.changeset > 0:
        parts.append(f"changeset={quoteattr(str(obj.changeset))}")
    if obj.uid > 0:
        parts += [f"uid={quoteattr(str(obj.uid))}", f"user={quoteattr(obj.user)}"]
    parts.append('visible="true"')
    if modified:
        parts.append('action="modify"')
    return " ".join(parts)


def _tags(tags: Iterable[tuple[str, str]]) -> str:
    return "".join(f"\n    <tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in tags)


def _close(tag: str, body: str) -> str:
    return f">{body}\n  </{tag}>\n" if body else "/>\n"


def _location(lon: float, lat: float) -> str:
    return f"lat={quoteattr(f'{lat:.7f}')} lon={quoteattr(f'{lon:.7f}')}"


class _Added:
    """The new nodes and ways, numbered -1, -2, ... each, written where their type's block ends."""

    def __init__(self, ways: list[NewWay]) -> None:
        self.ways = ways
        self.node_ids: list[list[int]] = []
        n = 0
        for way in ways:
            self.node_ids.append(list(range(-n - 1, -n - 1 - len(way.lonlat), -1)))
            n += len(way.lonlat)

    def nodes(self) -> str:
        return "".join(
            f'  <node id="{i}" visible="true" {_location(float(lon), float(lat))}/>\n'
            for way, ids in zip(self.ways, self.node_ids, strict=True)
            for i, (lon, lat) in zip(ids, way.lonlat, strict=True)
        )

    def way_elements(self) -> str:
        out = []
        for k, (way, ids) in enumerate(zip(self.ways, self.node_ids, strict=True)):
            body = "".join(f'\n    <nd ref="{i}"/>' for i in ids) + _tags(sorted(way.tags.items()))
            out.append(f'  <way id="{new_way_id(k)}" visible="true"' + _close("way", body))
        return "".join(out)


def _node(obj: osmium.osm.Node, moved: tuple[float, float] | None) -> str:
    lon, lat = moved if moved is not None else (obj.location.lon, obj.location.lat)
    where = _location(lon, lat) if obj.location.valid() or moved is not None else ""
    text = f"  <node {_attributes(obj, moved is not None)} {where}".rstrip()
    return text + _close("node", _tags((t.k, t.v) for t in obj.tags))


def _way(obj: osmium.osm.Way, change: dict[str, str] | None) -> str:
    tags = {t.k: t.v for t in obj.tags}
    if change is not None:
        tags.update(change)
    body = "".join(f'\n    <nd ref="{n.ref}"/>' for n in obj.nodes) + _tags(tags.items())
    return f"  <way {_attributes(obj, change is not None)}" + _close("way", body)


def _relation(obj: osmium.osm.Relation) -> str:
    body = "".join(
        f"\n    <member type={quoteattr({'n': 'node', 'w': 'way', 'r': 'relation'}[m.type])} "
        f"ref={quoteattr(str(m.ref))} role={quoteattr(m.role)}/>"
        for m in obj.members
    ) + _tags((t.k, t.v) for t in obj.tags)
    return f"  <relation {_attributes(obj, False)}" + _close("relation", body)


def _element(obj: osmium.osm.Node | osmium.osm.Way | osmium.osm.Relation, edits: MapEdits | None) -> str:
    """The object as written with ``edits`` (None: as it is in the source)."""
    if isinstance(obj, osmium.osm.Node):
        return _node(obj, edits.moved_nodes.get(obj.id) if edits is not None else None)
    if isinstance(obj, osmium.osm.Way):
        return _way(obj, edits.way_tags.get(obj.id) if edits is not None else None)
    return _relation(obj)


def _edited(obj: osmium.osm.Node | osmium.osm.Way | osmium.osm.Relation, edits: MapEdits) -> bool:
    if isinstance(obj, osmium.osm.Node):
        return obj.id in edits.moved_nodes
    return isinstance(obj, osmium.osm.Way) and obj.id in edits.way_tags


def write_edited_osm(source: Path, outputs: Sequence[tuple[MapEdits, IO[str]]]) -> None:
    """Copy every node, way and relation of ``source`` to each output as OSM XML, with its edits applied.

    A moved node and a way with new tags get ``action="modify"``; added ways and
    their nodes get negative ids and are written after the last object of their type.
    Several edits of one map (the study's whole drive's and its folds') read the
    source once, and an object none of them edits is rendered once for all.
    Raises :class:`~mapval_ros.errors.MapError` when ``source`` cannot be read.
    """
    added = [_Added(edits.new_ways) for edits, _ in outputs]
    for _, out in outputs:
        out.write('<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6" generator="mapval" upload="false">\n')
    stage = 0  # 0: nodes, 1: ways, 2: relations; the added objects go in when a stage ends
    try:
        for obj in osmium.FileProcessor(str(source)):
            if not isinstance(obj, (osmium.osm.Node, osmium.osm.Way, osmium.osm.Relation)):
                continue
            kind = {osmium.osm.Node: 0, osmium.osm.Way: 1, osmium.osm.Relation: 2}[type(obj)]
            while stage < kind:
                _end_stage(stage, added, outputs)
                stage += 1
            plain = None
            for edits, out in outputs:
                if _edited(obj, edits):
                    out.write(_element(obj, edits))
                else:
                    plain = plain if plain is not None else _element(obj, None)
                    out.write(plain)
    except (RuntimeError, ValueError, OverflowError, osmium.InvalidLocationError) as exc:
        raise unreadable(source, exc) from None
    while stage < 2:
        _end_stage(stage, added, outputs)
        stage += 1
    for _, out in outputs:
        out.write("</osm>\n")


def _end_stage(stage: int, added: list[_Added], outputs: Sequence[tuple[MapEdits, IO[str]]]) -> None:
    """The added nodes (``stage`` 0) or ways (1) of each output, where that type's block ends."""
    for new, (_, out) in zip(added, outputs, strict=True):
        out.write(new.nodes() if stage == 0 else new.way_elements())
