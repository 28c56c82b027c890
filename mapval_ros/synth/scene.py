"""Ray-cast Cityscapes-like frames over a map's roads: labels, a camera image and ground truths.

Every pixel's viewing ray (the real Cityscapes calibration, :mod:`mapval_ros.validation.camera`)
is followed through a simple world built around the map's road area:

- the ground plane z = 0, classified on a fine world raster: road where the map
  has road area, a sidewalk band beside it, terrain beyond, and from a set-back on
  a building block;
- buildings as vertical walls where the ray first enters a block (ray-marched per
  azimuth on the raster), up to a roof height that varies along the street;
- parked cars as boxes standing on the road edge (occluders: they hide the road behind);
- sky above everything, the ego vehicle's hood at the bottom rows and the
  rectification border at the image edges, as real Cityscapes ground truth has them.

A pixel takes the label of the first surface its ray meets. Because the road in
the labels comes from the same map the validator reads, a frame at its true pose
scores near 1; the injected errors (:func:`inject_error`) are ground polygons in
the vehicle frame whose visible area is measured on the ground, so a test can
compare it with the validator's FP/FN areas.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import shapely

from ..validation.camera import CameraModel
from ..validation.labels import ROAD, colorize
from ..map.tile import MapTile

#: The calibration of Cityscapes frame aachen_000001_000019 (camera/aachen_000001_000019_camera.json).
DEFAULT_CALIBRATION: dict = {
    "extrinsic": {"baseline": 0.209313, "pitch": 0.038, "roll": 0.0, "x": 1.7, "y": 0.1, "yaw": -0.0195, "z": 1.22},
    "intrinsic": {"fx": 2262.52, "fy": 2265.3017905988554, "u0": 1096.98, "v0": 513.137},
}

# Label ids used here (Cityscapes labelIds).
EGO_VEHICLE, BORDER, SIDEWALK, BUILDING, TERRAIN, SKY, CAR = 1, 2, 8, 11, 22, 23, 26

#: World raster cell (m): fine enough that the road edge is within 2.5 cm of the map's.
RASTER_CELL_M = 0.05
#: Half size of the world raster around the vehicle (m): the camera sees the ground well within it.
VIEW_RADIUS_M = 90.0
#: Sidewalk band beside the road, then terrain (front gardens) up to the building line.
SIDEWALK_M = 2.5
BUILDING_SETBACK_M = 5.0
#: Roof heights (m) vary per 12 m of facade between these.
ROOF_HEIGHT_M = (6.0, 16.0)
_FACADE_M = 12.0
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

    def __init__(self, tile: MapTile, cx: float, cy: float, radius_m: float = VIEW_RADIUS_M,
                 cell_m: float = RASTER_CELL_M) -> None:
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

        def ring_pixels(ring) -> np.ndarray:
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
        corners = [(self.x + c * a - s * b, self.y + s * a + c * b) for a, b in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))]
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
                car = ParkedCar(float(centre[0]), float(centre[1]), yaw, car_len, CAR_WIDTH_M,
                                float(rng.uniform(*CAR_HEIGHT_M)), palette[int(rng.integers(len(palette)))])
                fp = car.footprint
                if (shapely.within(fp, road_area) and not shapely.intersects(fp, corridor)
                        and not any(shapely.intersects(fp, other) for other in footprints)):
                    cars.append(car)
                    footprints.append(fp)
                t += car_len + float(rng.uniform(*CAR_SPACING_M))
    return cars


@dataclass
class Render:
    """A ray-cast frame: labelIds, the camera image (RGB) and, per pixel, where it meets the ground.

    ``ground_x``/``ground_y`` are vehicle-frame metres of the ground hit (NaN where the
    ray points up); ``shows_ground`` is true where that ground point is what the pixel
    shows (no car, wall, hood or border in front of it).
    """

    labels: np.ndarray
    rgb: np.ndarray
    ground_x: np.ndarray
    ground_y: np.ndarray
    shows_ground: np.ndarray


def ego_mask(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """The ego hood (a flat arc over the bottom rows) and the rectification border, as masks.

    In Cityscapes (e.g. aachen) the hood rises to a little under 10 % of the image height at the centre and
    the border is a thin band along the left, right and bottom edges.
    """
    u = (np.arange(width) - 0.55 * width) / (0.62 * width)
    rise = np.clip(1.0 - u * u, 0.0, None)
    top = height * (1.0 - 0.03 - 0.06 * np.sqrt(rise))
    rows = np.arange(height)[:, None]
    hood = rows >= top[None, :]
    band = max(1, round(width / 256))
    border = np.zeros((height, width), bool)
    border[:, :band] = border[:, -band:] = True
    border[-max(1, band // 2):, :] = True
    return hood, border


def render(camera: CameraModel, raster: GroundRaster, cars: list[ParkedCar], pose: Pose2D,
           rng: np.random.Generator) -> Render:
    """Ray-cast one frame of ``camera.width`` × ``camera.height`` at ``pose``."""
    w, h = camera.width, camera.height
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    d = camera.rays(uu, vv)
    dx, dy, dz = (d[:, k].reshape(h, w) for k in range(3))
    tx, ty, tz = camera.x, camera.y, camera.z
    horiz = np.hypot(dx, dy)

    # Ground hits (vehicle frame) and their class.
    down = dz < -1e-9
    lam_ground = np.where(down, -tz / np.where(down, dz, -1.0), np.inf)
    gx = np.where(down, tx + lam_ground * dx, np.nan)
    gy = np.where(down, ty + lam_ground * dy, np.nan)
    wx, wy = pose.to_world(np.nan_to_num(gx), np.nan_to_num(gy))
    ground_class = raster.lookup(wx, wy)

    # Buildings: per azimuth, the horizontal distance at which the ray enters a block.
    azimuth = np.arctan2(dy, dx)
    a_min, a_max = float(azimuth.min()), float(azimuth.max())
    n_bins = w
    bins = np.rint((azimuth - a_min) / (a_max - a_min) * (n_bins - 1)).astype(np.int64)
    wall_s, roof = _march_walls(raster, pose, tx, ty, np.linspace(a_min, a_max, n_bins))
    lam_wall = wall_s[bins] / horiz
    z_wall = tz + lam_wall * dz
    hits_wall = np.isfinite(lam_wall) & (z_wall >= 0.0) & (z_wall <= roof[bins])
    lam_wall = np.where(hits_wall, lam_wall, np.inf)

    # Parked cars: ray-box intersection in each car's frame, only over the car's image bounding box.
    lam_car = np.full((h, w), np.inf)
    car_id = np.full((h, w), -1, np.int32)
    for k, car in enumerate(cars):
        box = _car_pixels(camera, pose, car)
        if box is None:
            continue
        r0, r1, c0, c1 = box
        lam = _ray_box(car, pose, (tx, ty, tz), dx[r0:r1, c0:c1], dy[r0:r1, c0:c1], dz[r0:r1, c0:c1])
        closer = lam < lam_car[r0:r1, c0:c1]
        lam_car[r0:r1, c0:c1][closer] = lam[closer]
        car_id[r0:r1, c0:c1][closer] = k

    labels = np.full((h, w), SKY, np.uint8)
    shows_ground = down & (lam_ground < lam_wall) & (lam_ground < lam_car)
    # A ground hit inside a block that the azimuth march missed (a ray grazing a corner between
    # two bins) is the foot of the wall.
    foot = shows_ground & (ground_class == BUILDING)
    shows_ground &= ~foot
    hits_wall |= foot
    lam_wall = np.where(foot, lam_ground, lam_wall)
    labels[shows_ground] = ground_class[shows_ground]
    wall = hits_wall & (lam_wall < lam_car) & (lam_wall <= lam_ground)
    labels[wall] = BUILDING
    car = np.isfinite(lam_car) & (lam_car < lam_wall) & (lam_car < lam_ground)
    labels[car] = CAR
    hood, border = ego_mask(w, h)
    labels[hood] = EGO_VEHICLE
    labels[border] = BORDER
    shows_ground &= ~(hood | border)

    rgb = _camera_image(labels, lam_ground, roof[bins], z_wall, car_id, cars, vv, rng)
    return Render(labels=labels, rgb=rgb, ground_x=gx.astype(np.float32), ground_y=gy.astype(np.float32),
                  shows_ground=shows_ground)


def _march_walls(raster: GroundRaster, pose: Pose2D, tx: float, ty: float,
                 azimuths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal distance from the camera to the first building cell per azimuth (inf: none) and its roof height.

    The march runs to the raster's corner distance, so no ground hit inside the raster lies beyond it.
    """
    steps = np.arange(0.0, raster.shape[0] * raster.cell * 0.75, 2.0 * raster.cell)
    ca, sa = np.cos(azimuths), np.sin(azimuths)
    vx = tx + steps[None, :] * ca[:, None]
    vy = ty + steps[None, :] * sa[:, None]
    wx, wy = pose.to_world(vx, vy)
    row, col, inside = raster.index(wx, wy)
    block = inside & (raster.classes[row, col] == BUILDING)
    first = np.argmax(block, axis=1)
    found = block[np.arange(len(azimuths)), first]
    distance = np.where(found, steps[first], np.inf)
    hx = wx[np.arange(len(azimuths)), first]
    hy = wy[np.arange(len(azimuths)), first]
    facade = (np.floor(hx / _FACADE_M).astype(np.int64) * 73856093) ^ (np.floor(hy / _FACADE_M).astype(np.int64) * 19349663)
    frac = (facade % 9973) / 9973.0
    roof = ROOF_HEIGHT_M[0] + (ROOF_HEIGHT_M[1] - ROOF_HEIGHT_M[0]) * frac
    return distance, roof


def _car_pixels(camera: CameraModel, pose: Pose2D, car: ParkedCar) -> tuple[int, int, int, int] | None:
    """The image rows/cols a car's box can cover, or None when it is behind the camera or out of view."""
    corners = np.asarray(car.footprint.exterior.coords)[:4]
    vx, vy = pose.to_vehicle(corners[:, 0], corners[:, 1])
    if (vx - camera.x).max() <= 0.3:
        return None
    pts = np.array([[x, y, z] for x, y in zip(vx, vy) for z in (0.0, car.height)])
    c = (pts - camera.position) @ camera.rotation
    if (c[:, 0] <= 0.05).any():
        # Partly behind the camera (very close): test every pixel.
        return 0, camera.height, 0, camera.width
    u, v, _ = camera.project(pts)
    c0, c1 = int(max(0, math.floor(u.min()))), int(min(camera.width, math.ceil(u.max()) + 1))
    r0, r1 = int(max(0, math.floor(v.min()))), int(min(camera.height, math.ceil(v.max()) + 1))
    if c0 >= c1 or r0 >= r1:
        return None
    return r0, r1, c0, c1


def _ray_box(car: ParkedCar, pose: Pose2D, origin: tuple[float, float, float],
             dx: np.ndarray, dy: np.ndarray, dz: np.ndarray) -> np.ndarray:
    """Ray parameter at which rays from ``origin`` (vehicle frame) enter the car's box (inf: miss); slab method."""
    cvx, cvy = pose.to_vehicle(np.array([car.x]), np.array([car.y]))
    rel = car.yaw - pose.yaw
    c, s = math.cos(rel), math.sin(rel)
    ox, oy = origin[0] - float(cvx[0]), origin[1] - float(cvy[0])
    # Rotate into the car frame.
    lox, loy = c * ox + s * oy, -s * ox + c * oy
    ldx, ldy = c * dx + s * dy, -s * dx + c * dy
    enter = np.zeros(dx.shape)
    leave = np.full(dx.shape, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for o, dvec, lo, hi in ((lox, ldx, -car.length / 2, car.length / 2), (loy, ldy, -car.width / 2, car.width / 2),
                                (origin[2], dz, 0.0, car.height)):
            t1 = (lo - o) / dvec
            t2 = (hi - o) / dvec
            near = np.minimum(t1, t2)
            far = np.maximum(t1, t2)
            parallel = dvec == 0
            inside = (o >= lo) & (o <= hi)
            near = np.where(parallel, np.where(inside, -np.inf, np.inf), near)
            far = np.where(parallel, np.where(inside, np.inf, -np.inf), far)
            enter = np.maximum(enter, near)
            leave = np.minimum(leave, far)
    return np.where(enter <= leave, enter, np.inf)


#: Photo-like colours (RGB) per label for the camera image; the label palette would be too clean.
_PHOTO = np.zeros((256, 3), np.float32)
for _id, _rgb in {ROAD: (88, 88, 92), SIDEWALK: (150, 142, 140), TERRAIN: (92, 118, 58), BUILDING: (148, 126, 108),
                  SKY: (168, 196, 228), CAR: (60, 60, 60), EGO_VEHICLE: (24, 26, 30), BORDER: (0, 0, 0)}.items():
    _PHOTO[_id] = _rgb


def _camera_image(labels: np.ndarray, lam_ground: np.ndarray, roof: np.ndarray, z_wall: np.ndarray,
                  car_id: np.ndarray, cars: list[ParkedCar], vv: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A plausible RGB image: per-class colours, distance haze on the ground, facade tints, sensor noise."""
    img = _PHOTO[labels].copy()
    ground = np.isin(labels, (ROAD, SIDEWALK, TERRAIN))
    haze = np.clip(np.where(ground, lam_ground, 0.0) / 120.0, 0.0, 0.6)[..., None]
    img = img * (1 - haze) + np.array([170, 180, 190], np.float32) * haze
    wall = labels == BUILDING
    tint = ((roof - ROOF_HEIGHT_M[0]) / (ROOF_HEIGHT_M[1] - ROOF_HEIGHT_M[0]))[..., None]
    img = np.where(wall[..., None], img * (0.75 + 0.5 * tint), img)
    # Window rows on the facades: darker bands every 3 m of height.
    windows = wall & (np.mod(np.nan_to_num(z_wall), 3.0) > 1.6) & (np.mod(np.nan_to_num(z_wall), 3.0) < 2.6)
    img[windows] *= 0.55
    sky = labels == SKY
    img[sky] *= (0.85 + 0.25 * (vv[sky] / labels.shape[0]))[:, None]
    for k, car in enumerate(cars):
        sel = (car_id == k) & (labels == CAR)
        if sel.any():
            img[sel] = car.color
    img += rng.normal(0.0, 5.0, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class InjectedError:
    """A prediction error painted over the ground truth: the ground polygon (vehicle frame, m),
    the label painted, and the visible ground area (m²) of the wrong kind inside it."""

    kind: str
    polygon: tuple[tuple[float, float], ...]
    label: int
    area_m2: float
    polygon_area_m2: float


def visible_area(camera: CameraModel, frame: Render, raster: GroundRaster, pose: Pose2D,
                 polygon: shapely.Polygon, want_road: bool, step_m: float = 0.05) -> float:
    """Ground area (m²) inside ``polygon`` that the camera shows and whose map class is (not) road.

    Sampled on a ``step_m`` grid of ground points: each is projected into the image
    and counts when its pixel shows ground; this is the area a BEV of the painted
    pixels covers.
    """
    xmin, ymin, xmax, ymax = polygon.bounds
    gx, gy = np.meshgrid(np.arange(xmin + step_m / 2, xmax, step_m), np.arange(ymin + step_m / 2, ymax, step_m))
    gx, gy = gx.ravel(), gy.ravel()
    keep = shapely.contains_xy(polygon, gx, gy)
    gx, gy = gx[keep], gy[keep]
    u, v, valid = camera.project(np.column_stack([gx, gy, np.zeros_like(gx)]))
    col = np.clip(np.rint(np.nan_to_num(u)).astype(np.int64), 0, camera.width - 1)
    row = np.clip(np.rint(np.nan_to_num(v)).astype(np.int64), 0, camera.height - 1)
    seen = valid & frame.shows_ground[row, col]
    is_road = raster.lookup(*pose.to_world(gx, gy)) == ROAD
    return float(np.count_nonzero(seen & (is_road == want_road))) * step_m * step_m


#: Injected error patches by default: length along the road and width across it (m).
ERROR_PATCH_M = (8.0, 3.0)
_PATCH_STARTS_M = (9.0, 13.0, 7.0, 17.0, 21.0)


def _road_edge(raster: GroundRaster, pose: Pose2D, x: float, side: float, reach_m: float = 12.0) -> float | None:
    """Lateral distance (vehicle frame, m) from the vehicle's centre line to the road edge at ``x`` on one side."""
    offsets = np.arange(0.0, reach_m, 0.05)
    wx, wy = pose.to_world(np.full_like(offsets, x), side * offsets)
    off_road = np.flatnonzero(raster.lookup(wx, wy) != ROAD)
    return float(offsets[off_road[0]]) if len(off_road) and off_road[0] > 0 else None


def _candidates(raster: GroundRaster, pose: Pose2D, kind: str, rng: np.random.Generator,
                patch_m: tuple[float, float]) -> list[shapely.Polygon]:
    """Patches of ``patch_m`` (length, width) to try, in a seeded order: for ``fp`` bands just outside the
    road edge on either side (road bleeding into the sidewalk); for ``fn`` patches on the vehicle's lane ahead."""
    length, width = patch_m
    patches = []
    for x0 in _PATCH_STARTS_M:
        if kind == "fp":
            for side in rng.permutation([-1.0, 1.0]):
                edge = _road_edge(raster, pose, x0 + length / 2, side)
                if edge is not None:
                    y0, y1 = sorted((side * edge, side * (edge + width)))
                    patches.append(shapely.box(x0, y0, x0 + length, y1))
        else:
            for dy in (0.0, 0.75, -0.75):
                patches.append(shapely.box(x0, dy - width / 2, x0 + length, dy + width / 2))
    return patches


def inject_error(camera: CameraModel, frame: Render, raster: GroundRaster, pose: Pose2D, kind: str,
                 rng: np.random.Generator, min_area_m2: float = 8.0,
                 patch_m: tuple[float, float] = ERROR_PATCH_M) -> tuple[np.ndarray, InjectedError | None]:
    """A prediction: the ground truth with a false-positive (``"fp"``: non-road ground beside the road
    painted road) or false-negative (``"fn"``: road ahead painted sidewalk or terrain) patch of
    ``patch_m`` (length along the road, width across it, m); ``"none"`` keeps it clean.

    The first candidate patch with at least ``min_area_m2`` of visible ground of the
    right kind is used (None when no candidate has). Only pixels that show ground
    inside the polygon are painted, so the patch's area on the ground is what a
    bird's-eye view of the prediction shows.
    """
    labels = frame.labels.copy()
    if kind == "none":
        return labels, None
    if kind not in ("fp", "fn"):
        raise ValueError(f"unknown error kind {kind!r}")
    want_road = kind == "fn"
    paint = ROAD if kind == "fp" else (SIDEWALK if rng.random() < 0.5 else TERRAIN)
    for polygon in _candidates(raster, pose, kind, rng, patch_m):
        area = visible_area(camera, frame, raster, pose, polygon, want_road)
        if area < min_area_m2:
            continue
        inside = frame.shows_ground & shapely.contains_xy(polygon, np.nan_to_num(frame.ground_x, nan=-1e9),
                                                          np.nan_to_num(frame.ground_y, nan=-1e9))
        labels[inside] = paint
        ring = tuple((round(float(x), 3), round(float(y), 3)) for x, y in polygon.exterior.coords[:-1])
        return labels, InjectedError(kind, ring, paint, round(area, 3), round(float(polygon.area), 3))
    return labels, None


def palette_bgr(labels: np.ndarray) -> np.ndarray:
    """The Cityscapes colour image of labelIds, in OpenCV's channel order for writing."""
    return cv2.cvtColor(colorize(labels), cv2.COLOR_RGB2BGR)
