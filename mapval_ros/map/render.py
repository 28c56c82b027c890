"""A picture of a tile's road area around a point: what a user looks at to trust the map.

North up, or heading up (the vehicle's forward direction points to the top of the
image, as in the bird's-eye view). A scale bar, a north arrow and a caption say
how to read it; the tile's centre carries a vehicle marker.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import shapely

from .tile import MapTile

BACKGROUND = (236, 236, 236)  # colours are BGR (OpenCV)
ROAD = (70, 70, 70)
AREA_EDGE = (220, 120, 40)  # BGR: blue
CENTRELINE = (125, 125, 125)
INK = (20, 20, 20)
VEHICLE = (0, 0, 230)
_SHIFT = 4  # sub-pixel bits for OpenCV drawing
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _nice_length(target_m: float) -> float:
    """The largest 1, 2 or 5 × 10^k metres not above ``target_m``."""
    exp = 10.0 ** math.floor(math.log10(target_m))
    return max(m * exp for m in (1.0, 2.0, 5.0) if m * exp <= target_m)


class _View:
    """Local metres to pixels: centre of the image at the tile centre, ``heading_deg`` (compass) pointing up."""

    def __init__(self, size_px: int, half_width_m: float, heading_deg: float) -> None:
        self.size = size_px
        self.m_per_px = 2.0 * half_width_m / size_px
        h = math.radians(heading_deg)
        self.forward = np.array([math.sin(h), math.cos(h)])
        self.right = np.array([math.cos(h), -math.sin(h)])

    def pixels(self, xy: np.ndarray) -> np.ndarray:
        c = 0.5 * self.size
        u = c + xy @ self.right / self.m_per_px
        v = c - xy @ self.forward / self.m_per_px
        return np.column_stack([u, v])

    def screen_direction(self, east_north: np.ndarray) -> np.ndarray:
        """Pixel-space unit direction (u right, v down) of a local direction."""
        return np.array([east_north @ self.right, -(east_north @ self.forward)])


def _fixed(points: np.ndarray) -> np.ndarray:
    return np.round(points * (1 << _SHIFT)).astype(np.int32)


def _fill(image: np.ndarray, view: _View, geometry: shapely.Geometry, colour: tuple[int, int, int]) -> None:
    """Fill a (multi)polygon: exteriors in ``colour``, holes back in the background."""
    polygons = shapely.get_parts(geometry)
    exteriors = [_fixed(view.pixels(shapely.get_coordinates(shapely.get_exterior_ring(p)))) for p in polygons]
    holes = [
        _fixed(view.pixels(shapely.get_coordinates(r)))
        for p in polygons
        for r in shapely.get_interior_ring(p, np.arange(shapely.get_num_interior_rings(p)))
    ]
    if exteriors:
        cv2.fillPoly(image, exteriors, colour, cv2.LINE_AA, _SHIFT)
    if holes:
        cv2.fillPoly(image, holes, BACKGROUND, cv2.LINE_AA, _SHIFT)


def render_tile(tile: MapTile, half_width_m: float, heading_deg: float | None = None, size_px: int = 800) -> np.ndarray:
    """A BGR image (size_px × size_px) of the road area within ``half_width_m`` of the tile centre.

    ``heading_deg`` (compass degrees, clockwise from north) turns the picture so the
    heading points up; None draws north up.
    """
    view = _View(size_px, half_width_m, heading_deg or 0.0)
    image = np.full((size_px, size_px, 3), BACKGROUND, dtype=np.uint8)
    window = shapely.box(-1.5 * half_width_m, -1.5 * half_width_m, 1.5 * half_width_m, 1.5 * half_width_m)
    area = tile.road_area(window)
    if not area.is_empty:
        _fill(image, view, area, ROAD)
    is_area = np.ones(len(tile), dtype=bool)
    is_area[tile.segments.road] = False
    for poly in tile.polygons[is_area]:
        for part in shapely.get_parts(poly):
            ring = _fixed(view.pixels(shapely.get_coordinates(shapely.get_exterior_ring(part))))
            cv2.polylines(image, [ring], True, AREA_EDGE, 1, cv2.LINE_AA, _SHIFT)
    seg = tile.segments
    if len(seg):
        a, b = _fixed(view.pixels(seg.start)), _fixed(view.pixels(seg.end))
        lines = np.stack([a, b], axis=1)
        cv2.polylines(image, list(lines), False, CENTRELINE, 1, cv2.LINE_AA, _SHIFT)
    _vehicle(image, view, heading_deg)
    _scale_bar(image, view)
    _north_arrow(image, view)
    caption = (
        f"{tile.center_lat:.6f}, {tile.center_lon:.6f}  "
        f"{f'heading {heading_deg:.0f} deg up' if heading_deg is not None else 'north up'}  "
        f"{2 * half_width_m:.0f} m across  {len(tile)} roads"
    )
    cv2.rectangle(image, (0, 0), (size_px, 26), (255, 255, 255), cv2.FILLED)
    scale = 0.5
    while scale > 0.25 and cv2.getTextSize(caption, _FONT, scale, 1)[0][0] > size_px - 16:
        scale -= 0.05
    cv2.putText(image, caption, (8, 18), _FONT, scale, INK, 1, cv2.LINE_AA)
    return image


def _vehicle(image: np.ndarray, view: _View, heading_deg: float | None) -> None:
    c = np.array([0.5 * view.size, 0.5 * view.size])
    if heading_deg is None:
        cv2.circle(image, tuple(int(v) for v in c), 5, VEHICLE, cv2.FILLED, cv2.LINE_AA)
        return
    tip = c + np.array([0.0, -14.0])
    left, right = c + np.array([-7.0, 8.0]), c + np.array([7.0, 8.0])
    cv2.fillPoly(image, [_fixed(np.array([tip, left, c + np.array([0.0, 3.0]), right]))], VEHICLE, cv2.LINE_AA, _SHIFT)


def _scale_bar(image: np.ndarray, view: _View) -> None:
    length_m = _nice_length(0.25 * view.size * view.m_per_px)
    length_px = length_m / view.m_per_px
    x0, y0 = 20, view.size - 24
    x1 = int(round(x0 + length_px))
    cv2.rectangle(image, (x0 - 6, y0 - 26), (x1 + 6, y0 + 12), (255, 255, 255), cv2.FILLED)
    cv2.line(image, (x0, y0), (x1, y0), INK, 3)
    for x in (x0, x1):
        cv2.line(image, (x, y0 - 7), (x, y0 + 7), INK, 2)
    label = f"{length_m:.0f} m" if length_m >= 1 else f"{length_m:.2f} m"
    cv2.putText(image, label, (x0, y0 - 10), _FONT, 0.5, INK, 1, cv2.LINE_AA)


def _north_arrow(image: np.ndarray, view: _View) -> None:
    centre = np.array([view.size - 44.0, 74.0])
    d = view.screen_direction(np.array([0.0, 1.0]))
    normal = np.array([-d[1], d[0]])
    cv2.circle(image, tuple(int(v) for v in centre), 34, (255, 255, 255), cv2.FILLED, cv2.LINE_AA)
    tip, tail = centre + 14 * d, centre - 16 * d
    cv2.fillPoly(
        image, [_fixed(np.array([tip, tail + 8 * normal, centre - 6 * d, tail - 8 * normal]))], INK, cv2.LINE_AA, _SHIFT
    )
    label = centre + 25 * d - np.array([6.0, -6.0])
    cv2.putText(image, "N", (int(label[0]), int(label[1])), _FONT, 0.55, INK, 2, cv2.LINE_AA)
