"""The world the synthetic frames are ray-cast through, built around a map tile's road area.

- the ground plane z = 0, classified on a fine world raster (:class:`GroundRaster`):
  road where the map has road area, a sidewalk band beside it, terrain beyond,
  and from a set-back on a building block;
- buildings as vertical walls where a ray first enters a block, up to a roof
  height that varies along the street;
- parked cars as boxes standing on the road edge (:func:`place_parked_cars`;
  occluders: they hide the road behind).

Because the road of the world comes from the same map the validator reads, a
frame rendered at its true pose (:mod:`.raycast`) scores near 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import shapely

from ..map.tile import MapTile
from ..validation.labels import NAME_TO_ID, ROAD

#: The labels of the world (Cityscapes labelIds, by name).
SIDEWALK, BUILDING, TERRAIN = NAME_TO_ID["sidewalk"], NAME_TO_ID["building"], NAME_TO_ID["terrain"]

#: World raster cell (m): fine enough that the road edge is within 2.5 cm of the map's.
RASTER_CELL_M = 0.05
#: Half size of the world raster around the vehicle (m): the camera sees the ground well within it.
VIEW_RADIUS_M = 90.0
#: Sidewalk band beside the road, then terrain (front gardens) up to the building line.
SIDEWALK_M = 2.5
BUILDING_SETBACK_M = 5.0
#: Roof heights (m) vary per 12 m of facade between these.
ROOF_HEIGHT_M = (6.0, 16.0)
FACADE_M = 12.0
#: Parked cars: length, width, height ranges (m); roads narrower than the minimum have none.
CAR_LENGTH_M = (4.0, 4.9)
CAR_WIDTH_M = 1.8
CAR_HEIGHT_M = (1.45, 1.65)
CAR_MIN_ROAD_WIDTH_M = 5.0
CAR_SPACING_M = (7.0, 25.0)
#: The ego vehicle's own footprint and the lane ahead it drives (vehicle frame): no parked car there.
_EGO_CORRIDOR = shapely.box(-4.0, -1.4, 30.0, 1.4)


@dataclass(frozen=True)
class Pose2D:
    """A vehicle pose in the tile's local frame: origin below the rear axle (m) and ENU yaw (rad)."""

    x: float
    y: float
    yaw: float

    def to_world(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle-frame (x forward, y left) points to local (x east, y north)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return self.x + c * x - s * y, self.y + s * x + c * y

    def to_vehicle(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = np.asarray(x) - self.x, np.asarray(y) - self.y
        return c * dx + s * dy, -s * dx + c * dy


class GroundRaster:
    """The ground classes (road / sidewalk / terrain / building block) on a fine grid around a point.

    The road is the map tile's road area; the other classes follow from the
    distance to it. Lookups are exact at the road edge: points on cells within two
    cells of the edge are tested against the polygons themselves, so the labels'
    road boundary is the map's to floating-point precision, not to a cell. Outside
    the raster the ground is terrain and there are no buildings.
    """

    def __init__(
        self, tile: MapTile, cx: float, cy: float, radius_m: float = VIEW_RADIUS_M, cell_m: float = RASTER_CELL_M
    ) -> None:
        self.cell = cell_m
        self.x0 = cx - radius_m
        self.y0 = cy - radius_m
        n = int(round(2 * radius_m / cell_m))
        self.shape = (n, n)
        window = shapely.box(self.x0, self.y0, self.x0 + n * cell_m, self.y0 + n * cell_m)
        self.road_area = tile.road_area(window.buffer(1.0))
        shapely.prepare(self.road_area)
        road = np.zeros(self.shape, np.uint8)
        shift = 4  # cv2 fixed-point vertices: 1/16 cell
        scale = (1 << shift) / cell_m

        def ring_pixels(ring: shapely.LinearRing) -> np.ndarray:
            xy = np.asarray(ring.coords)[:, :2]
            # Cell (row, col) has its centre at (x0 + (col + 0.5) cell, y0 + (row + 0.5) cell).
            px = np.column_stack([(xy[:, 0] - self.x0) * scale, (xy[:, 1] - self.y0) * scale])
            return np.round(px - 0.5 * (1 << shift)).astype(np.int32)

        # Largest first, so a road lying in another's hole (a roundabout island road) is drawn after the hole.
        for poly in sorted(shapely.get_parts(self.road_area), key=lambda g: -g.area):
            if poly.geom_type != "Polygon" or poly.is_empty:
                continue
            cv2.fillPoly(road, [ring_pixels(poly.exterior)], 1, lineType=cv2.LINE_8, shift=shift)
            holes = [ring_pixels(r) for r in poly.interiors]
            if holes:
                cv2.fillPoly(road, holes, 0, lineType=cv2.LINE_8, shift=shift)
        distance = cv2.distanceTransform((road == 0).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        distance *= cell_m
        classes = np.full(self.shape, BUILDING, np.uint8)
        classes[distance <= BUILDING_SETBACK_M] = TERRAIN
        classes[distance <= SIDEWALK_M] = SIDEWALK
        classes[road == 1] = ROAD
        self.classes = classes
        kernel = np.ones((5, 5), np.uint8)
        self.edge = cv2.dilate(road, kernel) != cv2.erode(road, kernel)

    def index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raster (row, col) of local points and whether they are inside (rows go north)."""
        col = np.floor((np.asarray(x) - self.x0) / self.cell).astype(np.int64)
        row = np.floor((np.asarray(y) - self.y0) / self.cell).astype(np.int64)
        inside = (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])
        return np.where(inside, row, 0), np.where(inside, col, 0), inside

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Ground class at local points; terrain outside the raster; road edges tested exactly."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        row, col, inside = self.index(x, y)
        classes = np.where(inside, self.classes[row, col], TERRAIN).astype(np.uint8)
        near = inside & self.edge[row, col]
        if near.any():
            on_road = shapely.contains_xy(self.road_area, x[near], y[near])
            refined = classes[near]
            refined[on_road] = ROAD
            refined[~on_road & (refined == ROAD)] = SIDEWALK
            classes[near] = refined
        return classes


@dataclass(frozen=True)
class ParkedCar:
    """A box standing on the ground: centre (local m), yaw, length, width, height, body colour (RGB)."""

    x: float
    y: float
    yaw: float
    length: float
    width: float
    height: float
    color: tuple[int, int, int]

    @property
    def footprint(self) -> shapely.Polygon:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        hl, hw = self.length / 2, self.width / 2
        corners = [
            (self.x + c * a - s * b, self.y + s * a + c * b) for a, b in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))
        ]
        return shapely.Polygon(corners)


def place_parked_cars(tile: MapTile, pose: Pose2D, rng: np.random.Generator, reach_m: float = 60.0) -> list[ParkedCar]:
    """Cars parked along both edges of the roads near ``pose``, wholly on road, off the ego corridor."""
    near = tile.segments_near(pose.x, pose.y, reach_m)
    seg = tile.segments
    road_area = tile.road_area(shapely.Point(pose.x, pose.y).buffer(reach_m + 10.0))
    corridor = shapely.Polygon(np.column_stack(pose.to_world(*np.asarray(_EGO_CORRIDOR.exterior.coords).T)))
    palette = [(200, 200, 205), (30, 30, 35), (150, 20, 25), (20, 50, 120), (120, 120, 125), (230, 230, 230)]
    cars: list[ParkedCar] = []
    footprints: list[shapely.Polygon] = []
    for i in near:
        width = float(seg.width[i])
        length = float(seg.length[i])
        if width < CAR_MIN_ROAD_WIDTH_M or length < 6.0:
            continue
        direction = seg.direction[i]
        normal = np.array([-direction[1], direction[0]])
        yaw = math.atan2(direction[1], direction[0])
        for side in (-1.0, 1.0):
            t = float(rng.uniform(0.0, CAR_SPACING_M[1]))
            while t < length:
                car_len = float(rng.uniform(*CAR_LENGTH_M))
                centre = seg.start[i] + direction * t + normal * side * (width / 2 - CAR_WIDTH_M / 2 - 0.15)
                car = ParkedCar(
                    float(centre[0]),
                    float(centre[1]),
                    yaw,
                    car_len,
                    CAR_WIDTH_M,
                    float(rng.uniform(*CAR_HEIGHT_M)),
                    palette[int(rng.integers(len(palette)))],
                )
                fp = car.footprint
                if (
                    shapely.within(fp, road_area)
                    and not shapely.intersects(fp, corridor)
                    and not any(shapely.intersects(fp, other) for other in footprints)
                ):
                    cars.append(car)
                    footprints.append(fp)
                t += car_len + float(rng.uniform(*CAR_SPACING_M))
    return cars
