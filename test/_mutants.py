"""Seeded mutants of real input files, for the property tests and ``bench/fuzz.py``.

Each mutator takes the file's bytes and a ``random.Random`` and returns
``(mutant, corrupt)``: ``corrupt`` is True when the mutant certainly holds a value
no reader may accept (a JPEG for a label PNG, a heading of 1e308, a deleted
required key), so a run that still produces numbers from it is a bug; False when
the mutant may be harmless (a flipped bit in an ancillary PNG chunk, a changed
digit of a latitude).
"""

from __future__ import annotations

import gzip
import json
import random
import re

import cv2
import numpy as np

#: Values that no numeric field of a Cityscapes JSON can hold.
IMPOSSIBLE = [1e308, -1e308, float("nan"), float("inf"), "abc", "", None, True, [], {}, [1.0], "12.5"]
#: XML attribute values to put where a number or a time belongs.
XML_JUNK = [
    b"abc",
    b"nan",
    b"inf",
    b"-inf",
    b"95",
    b"-181",
    b"1e308",
    b"",
    b"0",
    b"-1",
    b"99999999999999999999",
    b"2015-13-45T25:61:00Z",
    b"\xff\xfe",
    b"&amp;",
    b"1,5",
    b"   ",
]


def mutate_bytes(data: bytes, rng: random.Random) -> tuple[bytes, bool]:
    """A structure-blind change: flipped bits, overwritten, inserted, deleted or repeated bytes, a truncation."""
    data = bytearray(data)
    kind = rng.choice(["flip", "overwrite", "insert", "delete", "repeat", "truncate", "swap"])
    n = len(data)
    if n == 0:
        return bytes(rng.randbytes(rng.randint(1, 64))), False
    at = rng.randrange(n)
    size = min(n - at, rng.choice([1, 2, 4, 16, 64, 256, 1024, 4096]))
    if kind == "flip":
        for _ in range(rng.randint(1, 8)):
            data[rng.randrange(n)] ^= 1 << rng.randrange(8)
    elif kind == "overwrite":
        data[at : at + size] = rng.randbytes(size)
    elif kind == "insert":
        data[at:at] = rng.randbytes(size)
    elif kind == "delete":
        del data[at : at + size]
    elif kind == "repeat":
        data[at:at] = data[at : at + size]
    elif kind == "truncate":
        del data[rng.randrange(n) :]
    else:
        other = rng.randrange(n)
        a, b = sorted((at, other))
        size = min(size, b - a, n - b)
        if size > 0:
            data[a : a + size], data[b : b + size] = data[b : b + size], data[a : a + size]
    return bytes(data), False


_ATTRIBUTE = re.compile(rb"""\b(lat|lon|id|ref|version|timestamp|k|v|changeset|uid|visible|action)=(["'])(.*?)\2""")
_ELEMENT = re.compile(rb"<(node|way|relation|nd|tag|member)\b[^>]*/?>")


def mutate_osm_xml(data: bytes, rng: random.Random) -> tuple[bytes, bool]:
    """OSM XML with an attribute value replaced, an element repeated, dropped or moved; else a byte-level change."""
    kind = rng.choice(["attribute", "attribute", "element_repeat", "element_drop", "element_move", "bytes"])
    if kind == "attribute":
        matches = list(_ATTRIBUTE.finditer(data))
        if matches:
            m = rng.choice(matches)
            value = rng.choice(XML_JUNK + [m.group(3)[::-1], m.group(3) + m.group(3)])
            return data[: m.start(3)] + value + data[m.end(3) :], False
    elif kind.startswith("element"):
        matches = list(_ELEMENT.finditer(data))
        if matches:
            m = rng.choice(matches)
            element = data[m.start() : m.end()]
            if kind == "element_repeat":
                return data[: m.end()] + element + data[m.end() :], False
            rest = data[: m.start()] + data[m.end() :]
            if kind == "element_drop":
                return rest, False
            to = rng.choice(list(_ELEMENT.finditer(rest)) or [m]).start()
            return rest[:to] + element + rest[to:], False
    return mutate_bytes(data, rng)


def _varint(data: bytes, at: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[at]
        at += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if byte < 0x80:
            return value, at


def pbf_blocks(data: bytes) -> list[bytes] | None:
    """A PBF file split into its blocks (4-byte length, BlobHeader, Blob), or None when it does not split cleanly."""
    blocks, at = [], 0
    try:
        while at < len(data):
            size = int.from_bytes(data[at : at + 4], "big")
            header, i, datasize = data[at + 4 : at + 4 + size], 0, None
            while i < len(header):  # BlobHeader fields; datasize is field 3, a varint
                tag, i = _varint(header, i)
                if tag & 7 == 0:
                    value, i = _varint(header, i)
                    datasize = value if tag >> 3 == 3 else datasize
                elif tag & 7 == 2:
                    length, i = _varint(header, i)
                    i += length
                else:
                    return None
            if datasize is None:
                return None
            end = at + 4 + size + datasize
            blocks.append(data[at:end])
            at = end
    except IndexError:
        return None
    return blocks if at == len(data) else None


def mutate_pbf(data: bytes, rng: random.Random) -> tuple[bytes, bool]:
    """A PBF with a data block repeated, dropped or moved (each block stays intact), or a byte-level change."""
    blocks = pbf_blocks(data)
    if not blocks or len(blocks) < 3 or rng.random() < 0.4:
        return mutate_bytes(data, rng)
    header, body = blocks[0], blocks[1:]
    k = rng.randrange(len(body))
    kind = rng.choice(["repeat", "drop", "move"])
    if kind == "repeat":
        body.insert(rng.randrange(len(body) + 1), body[k])
    elif kind == "drop":
        del body[k]
    else:
        block = body.pop(k)
        body.insert(rng.randrange(len(body) + 1), block)
    return header + b"".join(body), False


def mutate_gzip_xml(data: bytes, rng: random.Random) -> tuple[bytes, bool]:
    """A gzip OSM XML: half the mutants damage the compressed stream, half compress a mutated XML text."""
    if rng.random() < 0.5:
        return mutate_bytes(data, rng)
    mutant, corrupt = mutate_osm_xml(gzip.decompress(data), rng)
    return gzip.compress(mutant, mtime=0), corrupt


def _paths(value, prefix=()) -> list[tuple]:
    if isinstance(value, dict):
        out = []
        for key, item in value.items():
            out.append(prefix + (key,))
            out += _paths(item, prefix + (key,))
        return out
    return []


def mutate_json(data: bytes, rng: random.Random, optional: tuple[str, ...] = ()) -> tuple[bytes, bool]:
    """A Cityscapes JSON with a field set to an impossible value or deleted (corrupt), or a byte-level change.

    ``optional`` names keys whose deletion is harmless (the camera's ``baseline``).
    """
    try:
        doc = json.loads(data)
    except ValueError:
        return mutate_bytes(data, rng)
    paths = _paths(doc)
    kind = rng.choice(["value", "value", "delete", "type", "bytes"])
    if not paths or kind == "bytes":
        return mutate_bytes(data, rng)
    path = rng.choice(paths)
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    key = path[-1]
    if kind == "delete":
        del parent[key]
        return json.dumps(doc).encode(), key not in optional
    if kind == "type":
        doc = rng.choice([[], "text", 1.0, None])
        return json.dumps(doc).encode(), True
    parent[key] = rng.choice(IMPOSSIBLE)  # a number no field can hold, or a section without its fields
    return json.dumps(doc, allow_nan=True).encode(), key not in optional


def mutate_label_png(data: bytes, rng: random.Random, valid_max: int = 33) -> tuple[bytes, bool]:
    """A labelIds PNG re-encoded as JPEG, given values that are no label, resized or cropped; else byte-level."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    kind = rng.choice(["jpeg", "foreign_ids", "resize", "crop", "colour", "bytes", "bytes"])
    if image is None or kind == "bytes":
        return mutate_bytes(data, rng)
    h, w = image.shape[:2]
    if kind == "jpeg":
        ok, out = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, rng.randint(10, 100)])
        return out.tobytes(), True
    if kind == "foreign_ids":
        image = image.copy()
        y, x = rng.randrange(h), rng.randrange(w)
        image[y : y + rng.randint(1, 20), x : x + rng.randint(1, 20)] = rng.randint(valid_max + 1, 254)
        corrupt = True
    elif kind == "resize":
        size = (
            max(1, w + rng.choice([-1, 1]) * rng.randint(1, w // 2)),
            max(1, h + rng.choice([-1, 1]) * rng.randint(1, h // 2)),
        )
        image = cv2.resize(image, size, interpolation=cv2.INTER_NEAREST)
        corrupt = True  # the ground truth no longer matches its camera image
    elif kind == "crop":
        image = image[rng.randrange(h // 2) :, rng.randrange(1, w // 2) :]
        corrupt = True
    else:
        image = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image
        corrupt = True  # a labelIds PNG has one channel
    ok, out = cv2.imencode(".png", image)
    return out.tobytes(), corrupt


#: Values a damaged metadata.yaml holds instead of the right one.
JUNK = [
    "abc",
    "-1",
    "1e400",
    "99999999999999999999999",
    "[",
    "{a: b",
    "null",
    "''",
    "/bad topic",
    '"\\x00"',
    "sensor_msgs/msg/Nope",
    "!!python/object:os.system",
    "*alias",
    "- - -",
    "&a [*a]",
    "\t",
]


def mutate_mcap(data: bytes, rng: random.Random) -> tuple[bytes, bool]:
    """Up to four changes, two in three in the file's first 4 KiB or last 8 KiB (its header, schemas and
    channels; its summary and footer), where a byte is a length, an offset or a CRC: flipped bytes, an
    8-byte value overwritten, a zeroed run, a duplicated block, a truncation.

    One in four is :func:`mutate_bytes` instead (an insertion or deletion shifts every offset after it).
    Not certainly corrupt: a flip in a message index, which a replay does not read, leaves a playable bag.
    """
    if rng.random() < 0.25:
        return mutate_bytes(data, rng)
    out = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        size = len(out)
        if size == 0:
            break
        where = rng.choice(
            [rng.randrange(min(size, 4096)), rng.randrange(max(0, size - 8192), size), rng.randrange(size)]
        )
        kind = rng.choice(["flip", "flip", "set8", "zero", "duplicate", "truncate"])
        if kind == "flip":
            out[where] ^= rng.randint(1, 255)
        elif kind == "set8":
            out[where : where + 8] = rng.getrandbits(64).to_bytes(8, "little")
        elif kind == "zero":
            length = rng.randint(1, 64)
            out[where : where + length] = bytes(len(out[where : where + length]))
        elif kind == "duplicate":
            out[where:where] = out[rng.randrange(size) :][: rng.randint(1, 4096)]
        else:
            del out[where:]
    return bytes(out), False


def mutate_metadata_yaml(data: bytes, rng: random.Random) -> tuple[bytes, bool]:
    """A rosbag2 metadata.yaml with up to three lines given a junk value, dropped, repeated, cut or bit-flipped.

    Not certainly corrupt: the .mcap files describe themselves, so most such bags still play (with a warning).
    """
    lines = data.decode("utf-8", errors="surrogateescape").splitlines(keepends=True)
    for _ in range(rng.randint(1, 3)):
        if not lines:
            break
        k = rng.randrange(len(lines))
        kind = rng.choice(["value", "value", "drop", "repeat", "truncate", "flip"])
        if kind == "value":
            head, sep, _ = lines[k].partition(": ")
            indent = lines[k][: len(lines[k]) - len(lines[k].lstrip())]
            lines[k] = (head + sep if sep else indent + "- ") + rng.choice(JUNK) + "\n"
        elif kind == "drop":
            del lines[k]
        elif kind == "repeat":
            lines.insert(k, lines[k])
        elif kind == "truncate":
            lines[k:] = [lines[k][: rng.randint(0, len(lines[k]))]]
        elif lines[k]:
            raw = bytearray(lines[k].encode("utf-8", errors="surrogateescape"))
            raw[rng.randrange(len(raw))] ^= rng.randint(1, 255)
            lines[k] = raw.decode("utf-8", errors="surrogateescape")
    return "".join(lines).encode("utf-8", errors="surrogateescape"), False
