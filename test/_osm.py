"""Small hand-written OpenStreetMap files for the tests: real OSM XML, opened by the project's own reader."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from mapval_ros.geo import LocalFrame


def write_osm(
    path: Path,
    nodes: dict[int, tuple[float, float]],
    ways: list[tuple[int, list[int], dict]],
    relations: list[tuple[int, list[tuple[int, str]], dict]] = (),
) -> Path:
    """An OSM XML file: nodes {id: (lat, lon)}, ways [(id, node ids, tags)], relations [(id, [(way, role)], tags)]."""

    def tags(t: dict) -> str:
        return "".join(f"<tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in t.items())

    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<osm version="0.6" generator="test">']
    lines += [f'<node id="{i}" version="1" lat="{lat!r}" lon="{lon!r}"/>' for i, (lat, lon) in nodes.items()]
    lines += [
        f'<way id="{i}" version="1">' + "".join(f'<nd ref="{n}"/>' for n in nds) + tags(t) + "</way>"
        for i, nds, t in ways
    ]
    lines += [
        f'<relation id="{i}" version="1">'
        + "".join(f'<member type="way" ref="{w}" role="{r}"/>' for w, r in members)
        + tags(t)
        + "</relation>"
        for i, members, t in relations
    ]
    lines.append("</osm>")
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


#: Points of a crossroads, metres (east, north): a north-south street 1-2-3 and an east-west one 4-2-5.
CROSSROADS = ((0.0, -300.0), (0.0, 0.0), (0.0, 300.0), (-300.0, 0.0), (300.0, 0.0))


def local_roads(
    path: Path,
    lat: float,
    lon: float,
    points: Sequence[tuple[float, float]],
    ways: Sequence[Sequence[int]],
    width: float | str,
    highway: str = "residential",
) -> Path:
    """Ways of ``width`` m through ``points`` given in metres (east, north) of (lat, lon); node ids count from 1."""
    east, north = np.array(points, dtype=float).T
    lats, lons = LocalFrame(lat, lon).to_geodetic(east, north)
    nodes = {i + 1: (float(a), float(b)) for i, (a, b) in enumerate(zip(lats, lons, strict=True))}
    tags = {"highway": highway, "width": str(width)}
    return write_osm(path, nodes, [(k + 1, list(nds), tags) for k, nds in enumerate(ways)])


def _xml_objects(source: Path) -> tuple[list[dict], list[dict], list[dict]]:
    """Every node, way and relation of an OSM file as plain dicts, in the file's order."""
    import osmium

    nodes, ways, relations = [], [], []
    for obj in osmium.FileProcessor(str(source)):
        base = {"id": obj.id, "version": obj.version, "tags": {t.k: t.v for t in obj.tags}}
        if obj.is_node():
            nodes.append(dict(base, lat=obj.location.lat, lon=obj.location.lon))
        elif obj.is_way():
            ways.append(dict(base, nodes=[n.ref for n in obj.nodes]))
        elif obj.is_relation():
            relations.append(dict(base, members=[(m.type, m.ref, m.role) for m in obj.members]))
    return nodes, ways, relations


_MEMBER_TYPE = {"n": "node", "w": "way", "r": "relation"}


def _xml(objects: tuple[list[dict], list[dict], list[dict]], q: str, generator: str, extra: str = "") -> str:
    """OSM XML with attribute quote ``q`` (CGImap writes ", JOSM ')."""

    def attrs(o: dict, *keys: str) -> str:
        out = [f"id={q}{o['id']}{q}"]
        if "action" in o:
            out.append(f"action={q}{o['action']}{q}")
        out.append(f"visible={q}true{q}")
        if o.get("version"):
            out.append(f"version={q}{o['version']}{q}")
        out += [f"{k}={q}{o[k]!r}{q}" for k in keys]
        return " ".join(out)

    def tags(o: dict) -> str:
        return "".join(f"\n    <tag k={quoteattr(k)} v={quoteattr(v)}/>" for k, v in o["tags"].items())

    nodes, ways, relations = objects
    lines = [
        f"<?xml version={q}1.0{q} encoding={q}UTF-8{q}?>",
        f"<osm version={q}0.6{q} generator={q}{generator}{q}{extra}>",
    ]
    for n in nodes:
        body = tags(n)
        lines.append(f"  <node {attrs(n, 'lat', 'lon')}" + (f">{body}\n  </node>" if body else "/>"))
    for w in ways:
        nds = "".join(f"\n    <nd ref={q}{r}{q}/>" for r in w["nodes"])
        lines.append(f"  <way {attrs(w)}>{nds}{tags(w)}\n  </way>")
    for r in relations:
        members = "".join(
            f"\n    <member type={q}{_MEMBER_TYPE[t]}{q} ref={q}{ref}{q} role={quoteattr(role)}/>"
            for t, ref, role in r["members"]
        )
        lines.append(f"  <relation {attrs(r)}>{members}{tags(r)}\n  </relation>")
    lines.append("</osm>")
    return "\n".join(lines) + "\n"


def write_cgimap_export(source: Path, path: Path, seed: int = 0) -> Path:
    """``source`` as older CGImap versions (openstreetmap.org's Export) write it: each kind out of id order."""
    rng = np.random.default_rng(seed)
    objects = tuple([group[i] for i in rng.permutation(len(group))] for group in _xml_objects(source))
    path.write_text(
        _xml(
            objects,
            '"',
            "CGImap 0.5.6 (1234 thorn-01.openstreetmap.org)",
            ' copyright="OpenStreetMap and contributors"',
        ),
        encoding="utf-8",
    )
    return path


def write_josm_file(source: Path, path: Path, seed: int = 0, new_fraction: float = 0.3) -> tuple[Path, int]:
    """``source`` as JOSM saves it after an edit; returns (path, road ways the user deleted in it).

    A share of nodes and ways are new objects (negative ids, no version,
    ``action='modify'``), some others ``action='modify'``; each road way also gets a
    deleted twin (``action='delete'``, a fresh id, nodes of its own) that must not be
    read. Order as JOSM's writer: per type, negative ids by their absolute value, then
    positive ids ascending.
    """
    rng = np.random.default_rng(seed)
    nodes, ways, relations = _xml_objects(source)
    renamed: dict[tuple[str, int], int] = {}
    for kind, group in (("n", nodes), ("w", ways)):
        for k, obj in enumerate(o for o in group if rng.random() < new_fraction):
            renamed[(kind, obj["id"])] = -(k + 1)
    for kind, group in (("n", nodes), ("w", ways), ("r", relations)):
        for obj in group:
            new = renamed.get((kind, obj["id"]))
            if new is not None:
                obj.update(id=new, version=None, action="modify")
            elif rng.random() < 0.1:
                obj["action"] = "modify"
    for w in ways:
        w["nodes"] = [renamed.get(("n", r), r) for r in w["nodes"]]
    for r in relations:
        r["members"] = [(t, renamed.get((t, ref), ref), role) for t, ref, role in r["members"]]
    top_node = max(n["id"] for n in nodes)
    top_way = max(w["id"] for w in ways)
    deleted = 0
    by_id = {n["id"]: n for n in nodes}
    for w in [w for w in ways if "highway" in w["tags"]]:
        twin_nodes = []
        for ref in w["nodes"]:
            top_node += 1
            n = by_id[ref] if ref in by_id else None
            if n is None:
                continue
            nodes.append(
                {"id": top_node, "version": 1, "tags": {}, "lat": n["lat"] + 0.001, "lon": n["lon"], "action": "delete"}
            )
            twin_nodes.append(top_node)
        top_way += 1
        ways.append({"id": top_way, "version": 2, "tags": dict(w["tags"]), "nodes": twin_nodes, "action": "delete"})
        deleted += 1

    def josm_order(o: dict) -> tuple[int, int]:
        return (0, -o["id"]) if o["id"] < 0 else (1, o["id"])

    objects = tuple(sorted(group, key=josm_order) for group in (nodes, ways, relations))
    path.write_text(_xml(objects, "'", "JOSM", " upload='false'"), encoding="utf-8")
    return path, deleted


#: A straight north-south residential road (:func:`north_south`): its longitude and end latitudes.
LON = 8.65
LAT0, LAT1 = 49.87, 49.88


def north_south(tmp_path: Path, width: str = "8") -> Path:
    """``ns.osm`` in ``tmp_path``: the road from LAT0 to LAT1 along LON in ten segments, ``width`` tagged."""
    nodes = {i + 1: (LAT0 + (LAT1 - LAT0) * i / 10, LON) for i in range(11)}
    return write_osm(tmp_path / "ns.osm", nodes, [(100, list(nodes), {"highway": "residential", "width": width})])
