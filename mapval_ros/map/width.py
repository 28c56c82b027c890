"""Carriageway width of an OSM way from its tags: the one place that reads width and lanes tags.

Order (docs/map.md; the paper leaves it open): ``width:carriageway``, then ``width`` (both the paved surface
for cars when mapped on a road), then the sum of ``width:lanes``, then the lane
count × lane width, then the per-class default for a one- or two-way road. A tag
that does not parse or gives an implausible value is rejected and the next source
is tried, so a typo never becomes a 200 m road.
"""

from __future__ import annotations

import re
from enum import IntEnum
from typing import NamedTuple, Protocol

from .config import RoadConfig


class Tags(Protocol):
    """Read access to a way's tags: a dict, or osmium's TagList (which is no Mapping)."""

    def __contains__(self, key: str, /) -> bool: ...
    def __getitem__(self, key: str, /) -> str: ...
    def get(self, key: str, default: str | None = None, /) -> str | None: ...


FOOT_M = 0.3048
INCH_M = 0.0254

_METRIC = re.compile(r"^(\d+(?:\.\d*)?|\.\d+)\s*(m|meters?|metres?|cm|km)?$")
_IMPERIAL = re.compile(r"^(?:(\d+(?:\.\d*)?)\s*(?:'|ft|feet|foot))?\s*(?:(\d+(?:\.\d*)?)\s*(?:\"|''|in|inch|inches))?$")
_METRIC_SCALE = {
    None: 1.0,
    "m": 1.0,
    "meter": 1.0,
    "meters": 1.0,
    "metre": 1.0,
    "metres": 1.0,
    "cm": 0.01,
    "km": 1000.0,
}
_ONEWAY_YES = frozenset({"yes", "true", "1", "-1", "reversible", "alternating"})
_ONEWAY_JUNCTIONS = frozenset({"roundabout", "circular"})


class WidthSource(IntEnum):
    """Where a way's width came from (stored per road, counted by ``mapval map info``)."""

    DEFAULT = 0
    TAG = 1
    LANE_WIDTHS = 2
    LANES = 3
    #: A Lanelet2 lanelet: the mean distance between its bounds (its surface is the polygon between them).
    BOUNDS = 4


def parse_length(text: str | None) -> float | None:
    """A length tag in metres: "7", "7 m", "7.5m", "7,5", "24'", "12'6\"", "3 ft"; None when it does not parse.

    A comma is read as a decimal point (a common European way of writing "7,5");
    ranges ("3-4"), lists ("5;6") and words ("narrow") are rejected.
    """
    if text is None:
        return None
    s = text.strip().lower().replace(",", ".")
    if not s:
        return None
    m = _METRIC.match(s)
    if m:
        return float(m.group(1)) * _METRIC_SCALE[m.group(2)]
    m = _IMPERIAL.match(s)
    if m and (m.group(1) or m.group(2)):
        return float(m.group(1) or 0.0) * FOOT_M + float(m.group(2) or 0.0) * INCH_M
    return None


def parse_lanes(text: str | None, max_lanes: int) -> int | None:
    """A lane count 1..max_lanes, or None ("2;3", "0", "many" and 40 are rejected)."""
    if text is None:
        return None
    s = text.strip()
    if not s.isdigit():
        return None
    n = int(s)
    return n if 1 <= n <= max_lanes else None


def is_oneway(tags: Tags, highway: str, config: RoadConfig) -> bool:
    """One-way for the width table: an explicit oneway tag, a roundabout, or a class that implies it."""
    value = tags.get("oneway")
    if value is not None:
        return value.strip().lower() in _ONEWAY_YES
    return tags.get("junction") in _ONEWAY_JUNCTIONS or highway in config.implied_oneway


def _plausible(width: float | None, config: RoadConfig) -> float | None:
    lo, hi = config.width_range_m
    return width if width is not None and lo <= width <= hi else None


_LANE_KEYS = ("lanes", "lanes:forward", "lanes:backward", "lanes:both_ways")


def _lane_count(tags: Tags, oneway: bool, config: RoadConfig) -> tuple[int | None, bool]:
    """(lane count or None, whether a lanes tag was present but junk).

    ``lanes`` (all directions); else ``lanes:forward`` + ``lanes:backward`` (+
    ``lanes:both_ways``). On a two-way road with only one of forward/backward
    tagged, the other direction counts as one lane. A sum above ``max_lanes`` is
    junk too.
    """
    parsed = {key: parse_lanes(tags.get(key), config.max_lanes) for key in _LANE_KEYS}
    junk = any(key in tags and parsed[key] is None for key in _LANE_KEYS)
    if parsed["lanes"] is not None:
        return parsed["lanes"], junk
    forward, backward = parsed["lanes:forward"], parsed["lanes:backward"]
    if forward is None and backward is None:
        return None, junk
    if oneway:
        total = (forward or 0) + (backward or 0)
    else:
        total = (forward or 1) + (backward or 1)
    total += parsed["lanes:both_ways"] or 0
    return (total, junk) if total <= config.max_lanes else (None, True)


class WayWidth(NamedTuple):
    """A road way's width, where it came from, and which of its tags were present but rejected."""

    width: float
    source: WidthSource
    width_rejected: bool
    lanes_rejected: bool = False


def way_width(tags: Tags, highway: str, config: RoadConfig) -> WayWidth:
    """The width of a road way; a tag is looked at (and can be rejected) only when no earlier source gave a width."""
    rejected = False
    for key in ("width:carriageway", "width"):
        if key in tags:
            width = _plausible(parse_length(tags[key]), config)
            if width is not None:
                return WayWidth(width, WidthSource.TAG, rejected)
            rejected = True
    if "width:lanes" in tags:
        parts = [parse_length(p) for p in tags["width:lanes"].split("|")]
        widths = [p for p in parts if p is not None and p > 0]
        width = _plausible(sum(widths), config) if len(widths) == len(parts) else None
        if width is not None:
            return WayWidth(width, WidthSource.LANE_WIDTHS, rejected)
        rejected = True
    oneway = is_oneway(tags, highway, config)
    lanes, lanes_rejected = _lane_count(tags, oneway, config)
    if lanes is not None:
        width = _plausible(lanes * config.lane_width_m, config)
        if width is not None:
            return WayWidth(width, WidthSource.LANES, rejected, lanes_rejected)
    two_way, one_way = config.default_width_m[highway]
    return WayWidth(one_way if oneway else two_way, WidthSource.DEFAULT, rejected, lanes_rejected)
