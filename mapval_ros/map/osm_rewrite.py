"""OSM files as editors and the OSM API write them, rewritten into the form libosmium reads.

libosmium's fast path (its node location store and area assembler) needs a file
sorted by type and id, with positive ids and each object once. Maps that users
really have are not always like that:

- openstreetmap.org's Export and API ``map`` call (CGImap) list ways out of id order;
- JOSM files hold new objects with negative ids, and objects the user deleted,
  marked ``action="delete"`` (an attribute libosmium does not read), which must be
  left out;
- a file joined from pieces, or damaged, holds an object twice.

:func:`scan_xml` finds these in an XML file with a byte-level search (no XML
parser in Python: a few per cent of libosmium's own parse). :func:`rewrite`
copies the file's objects into a sorted PBF with positive ids, leaving out
deleted objects and later copies of an id (the first in the file is kept); it
holds the whole file in memory, which suits the exports and editor files that
need it. New objects get ids above the file's largest of their type.
"""

from __future__ import annotations

import bz2
import gzip
import re
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import osmium
from numpy.typing import NDArray
from osmium.osm import mutable

from ..errors import MapError

XML_SUFFIXES = (".osm", ".osm.gz", ".osm.bz2")
_CHUNK_BYTES = 16 << 20
_OBJECT = re.compile(rb"<(node|way|relation)\s[^>]*?\bid\s*=\s*[\"'](-?\d+)[\"']")
_DELETED = re.compile(rb"<(node|way|relation)\s[^>]*?\baction\s*=\s*[\"']delete[\"'][^>]*>")
_ID = re.compile(rb"\bid\s*=\s*[\"'](-?\d+)[\"']")
_KIND = {b"node": "n", b"way": "w", b"relation": "r"}
_KIND_ORDER = {b"node": 0, b"way": 1, b"relation": 2}


def unreadable(path: Path, exc: BaseException) -> MapError:
    """The one-line error for a file that libosmium (or a decompressor) cannot read."""
    detail = " ".join(str(exc).split()) or type(exc).__name__
    return MapError(f"{path}: not a readable OSM file (corrupt or truncated?): {detail}")


def is_xml_path(path: Path) -> bool:
    return path.name.lower().endswith(XML_SUFFIXES)


@dataclass
class XmlScan:
    """What the byte-level scan of an XML file found that the fast path cannot take."""

    deleted: set[tuple[str, int]] = field(default_factory=set)
    duplicates: int = 0
    negative_ids: bool = False
    out_of_order: bool = False

    @property
    def irregular(self) -> bool:
        return bool(self.deleted or self.duplicates or self.negative_ids or self.out_of_order)


def _chunks(path: Path) -> Iterator[bytes]:
    """The file's (decompressed) text in pieces that end just before a ``<``, so no tag is split."""
    name = path.name.lower()
    opener = gzip.open if name.endswith(".gz") else bz2.open if name.endswith(".bz2") else open
    rest = b""
    with opener(path, "rb") as f:
        while block := f.read(_CHUNK_BYTES):
            block = rest + block
            cut = block.rfind(b"<")
            if cut <= 0:
                rest = block
                continue
            rest = block[cut:]
            yield block[:cut]
    if rest:
        yield rest


def scan_xml(path: Path) -> XmlScan:
    """Deleted objects, repeated ids, negative ids and objects out of type-and-id order in an XML file."""
    scan = XmlScan()
    kinds: list[np.ndarray] = []
    ids: list[np.ndarray] = []
    try:
        for chunk in _chunks(path):
            found = _OBJECT.findall(chunk)
            if found:
                kinds.append(np.fromiter((_KIND_ORDER[k] for k, _ in found), np.int8, len(found)))
                ids.append(np.fromiter((int(i) for _, i in found), np.int64, len(found)))
            if b"action" in chunk:
                for match in _DELETED.finditer(chunk):
                    id_match = _ID.search(match.group(0))
                    if id_match is not None:
                        scan.deleted.add((_KIND[match.group(1)], int(id_match.group(1))))
    except (OSError, EOFError, zlib.error) as exc:
        raise unreadable(path, exc) from None
    if not ids:
        return scan
    kind = np.concatenate(kinds)
    object_id = np.concatenate(ids)
    # A negative reference without its negative object is a missing node: the fast path cuts the way there.
    scan.negative_ids = bool((object_id < 0).any())
    # Sorted means by type (nodes, ways, relations), then by id; equal neighbours are repeats.
    same_kind = kind[1:] == kind[:-1]
    scan.out_of_order = bool((kind[1:] < kind[:-1]).any() or (same_kind & (object_id[1:] < object_id[:-1])).any())
    keys = object_id * 4 + kind  # one integer per (type, id): OSM ids stay far below 2**61
    scan.duplicates = len(keys) - len(np.unique(keys))
    return scan


@dataclass
class RewriteCounts:
    """What :func:`rewrite` left out or changed."""

    deleted: int = 0
    duplicates: int = 0
    new_objects: int = 0


#: Tags the road reader looks at; an object without one of these keys is copied without tags.
_ROAD_KEYS = ("highway", "area:highway")


def _road_tags(obj: osmium.osm.Way | osmium.osm.Relation) -> dict[str, str]:
    tags = obj.tags
    return {t.k: t.v for t in tags} if any(key in tags for key in _ROAD_KEYS) else {}


class _Objects:
    """One type's objects in file order: ids, and per object what the road reader needs."""

    def __init__(self) -> None:
        self.ids: list[int] = []
        self.data: list[object] = []

    def keep(self, counts: RewriteCounts) -> tuple[np.ndarray, np.ndarray]:
        """(ids, indices into ``data``) of each id's first copy, sorted by id; repeats are counted."""
        ids = np.array(self.ids, dtype=np.int64)
        unique, first = np.unique(ids, return_index=True)
        counts.duplicates += len(ids) - len(unique)
        return unique, first

    @staticmethod
    def renumber(ids: NDArray[np.int64], referenced: int) -> NDArray[np.int64]:
        """Negative ids become ids above the largest positive one, in the order of their absolute value.

        ``referenced`` is the largest id any object refers to: a way cut at the extract
        border names nodes the file lacks, and a new node must not take such an id.
        """
        negative = ids < 0
        if not negative.any():
            return ids
        top = max(int(ids.max()), referenced, 0)
        out: NDArray[np.int64] = ids.copy()
        order = np.argsort(-ids[negative], kind="stable")
        new = np.empty(int(negative.sum()), dtype=np.int64)
        new[order] = top + 1 + np.arange(len(order))
        out[negative] = new
        return out


def _mapping(old: np.ndarray, new: np.ndarray) -> dict[int, int]:
    changed = old != new
    mapping: dict[int, int] = dict(zip(old[changed].tolist(), new[changed].tolist(), strict=True))
    return mapping


def rewrite(path: Path, out: Path, deleted: set[tuple[str, int]]) -> RewriteCounts:
    """Write ``path``'s objects to ``out`` (a ``.osm.pbf``) sorted, with positive ids, each once, ``deleted`` left out.

    Only what the road reader uses is copied: node locations, every way's nodes,
    relation members, and the tags of objects with a road key.
    """
    counts = RewriteCounts()
    objects, referenced = _read(path, deleted, counts)
    kept = {kind: group.keep(counts) for kind, group in objects.items()}
    new_ids = {kind: _Objects.renumber(ids, referenced[kind]) for kind, (ids, _) in kept.items()}
    counts.new_objects = sum(int((ids < 0).sum()) for ids, _ in kept.values())
    renamed = {kind: _mapping(kept[kind][0], new_ids[kind]) for kind in objects}
    try:
        with osmium.SimpleWriter(str(out), overwrite=True) as writer:
            for kind, group in objects.items():
                first = kept[kind][1]
                new = new_ids[kind]
                for k in np.argsort(new, kind="stable").tolist():
                    _write_object(writer, kind, int(new[k]), group.data[first[k]], renamed)
    except (RuntimeError, ValueError, OverflowError) as exc:
        raise unreadable(path, exc) from None
    return counts


def _read(
    path: Path, deleted: set[tuple[str, int]], counts: RewriteCounts
) -> tuple[dict[str, _Objects], dict[str, int]]:
    """The nodes, ways and relations of ``path`` (``deleted`` and invisible ones counted, not kept) and, per kind,
    the highest id referenced from another object."""
    objects = {"n": _Objects(), "w": _Objects(), "r": _Objects()}
    referenced = dict.fromkeys(objects, 0)
    gone = {kind: {i for k, i in deleted if k == kind} for kind in objects}
    try:
        for obj in osmium.FileProcessor(str(path)):
            if not isinstance(obj, (osmium.osm.Node, osmium.osm.Way, osmium.osm.Relation)):
                continue  # changesets
            kind = obj.type_str()
            group = objects[kind]
            if obj.id in gone[kind] or not obj.visible:
                counts.deleted += 1
                continue
            group.ids.append(obj.id)
            if isinstance(obj, osmium.osm.Node):
                loc = obj.location
                group.data.append((loc.x, loc.y))
            elif isinstance(obj, osmium.osm.Way):
                refs = [n.ref for n in obj.nodes]
                referenced["n"] = max(referenced["n"], max(refs, default=0))
                group.data.append((refs, _road_tags(obj)))
            else:
                tags = _road_tags(obj)
                members = [(m.type, m.ref, m.role) for m in obj.members] if tags else []
                for member_kind, ref, _ in members:
                    if member_kind in referenced:
                        referenced[member_kind] = max(referenced[member_kind], ref)
                group.data.append((members, tags))
    except (RuntimeError, ValueError, OverflowError, IndexError, osmium.InvalidLocationError) as exc:
        raise unreadable(path, exc) from None
    return objects, referenced


#: A node without a position, as osmium marks it (its coordinates out of range).
_UNDEFINED = osmium.osm.Location()


def _write_object(
    writer: osmium.SimpleWriter, kind: str, object_id: int, item: Any, renamed: dict[str, dict[int, int]]
) -> None:
    """One node, way or relation as read by :func:`_read`, under its new id and with its references renamed."""
    if kind == "n":
        x, y = item
        location = _UNDEFINED if x == _UNDEFINED.x or y == _UNDEFINED.y else osmium.osm.Location(x / 1e7, y / 1e7)
        writer.add_node(mutable.Node(id=object_id, version=1, location=location))
    elif kind == "w":
        refs, tags = item
        nodes = renamed["n"]
        writer.add_way(
            mutable.Way(id=object_id, version=1, tags=tags, nodes=[nodes.get(r, r) for r in refs] if nodes else refs)
        )
    else:
        members, tags = item
        writer.add_relation(
            mutable.Relation(
                id=object_id,
                version=1,
                tags=tags,
                members=[(t, renamed[t].get(ref, ref), role) for t, ref, role in members],
            )
        )
