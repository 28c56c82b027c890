"""Ray-cast Cityscapes-like frames through the synthetic world: labels, camera image, where each pixel meets the ground.

Every pixel's viewing ray (the real Cityscapes calibration,
:mod:`mapval_ros.validation.camera`) is followed through the world of
:mod:`.world`; a pixel takes the label of the first surface its ray meets: the
ground, a building wall (ray-marched per azimuth on the raster), a parked car,
or the sky above everything. The ego vehicle's hood at the bottom rows and the
rectification border at the image edges are drawn as real Cityscapes ground
truth has them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..validation.camera import CameraModel
from ..validation.labels import EGO_VEHICLE, NAME_TO_ID, ROAD, colorize
from .world import BUILDING, FACADE_M, ROOF_HEIGHT_M, SIDEWALK, TERRAIN, GroundRaster, ParkedCar, Pose2D

#: The labels only the camera sees (Cityscapes labelIds, by name).
BORDER, SKY, CAR = NAME_TO_ID["rectification border"], NAME_TO_ID["sky"], NAME_TO_ID["car"]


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
    border[-max(1, band // 2) :, :] = True
    return hood, border


def render(
    camera: CameraModel, raster: GroundRaster, cars: list[ParkedCar], pose: Pose2D, rng: np.random.Generator
) -> Render:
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
    lam_car, car_id = _cast_cars(camera, pose, cars, dx, dy, dz)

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
    return Render(
        labels=labels,
        rgb=rgb,
        ground_x=gx.astype(np.float32),
        ground_y=gy.astype(np.float32),
        shows_ground=shows_ground,
    )


def _cast_cars(
    camera: CameraModel, pose: Pose2D, cars: list[ParkedCar], dx: np.ndarray, dy: np.ndarray, dz: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, the ray length to the nearest parked car (inf for none) and that car's index (-1): a ray-box
    intersection in each car's frame, only over the car's image bounding box."""
    lam_car = np.full(dx.shape, np.inf)
    car_id = np.full(dx.shape, -1, np.int32)
    origin = (camera.x, camera.y, camera.z)
    for k, car in enumerate(cars):
        box = _car_pixels(camera, pose, car)
        if box is None:
            continue
        r0, r1, c0, c1 = box
        lam = _ray_box(car, pose, origin, dx[r0:r1, c0:c1], dy[r0:r1, c0:c1], dz[r0:r1, c0:c1])
        closer = lam < lam_car[r0:r1, c0:c1]
        lam_car[r0:r1, c0:c1][closer] = lam[closer]
        car_id[r0:r1, c0:c1][closer] = k
    return lam_car, car_id


def _march_walls(
    raster: GroundRaster, pose: Pose2D, tx: float, ty: float, azimuths: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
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
    facade = (np.floor(hx / FACADE_M).astype(np.int64) * 73856093) ^ (
        np.floor(hy / FACADE_M).astype(np.int64) * 19349663
    )
    frac = (facade % 9973) / 9973.0
    roof = ROOF_HEIGHT_M[0] + (ROOF_HEIGHT_M[1] - ROOF_HEIGHT_M[0]) * frac
    return distance, roof


def _car_pixels(camera: CameraModel, pose: Pose2D, car: ParkedCar) -> tuple[int, int, int, int] | None:
    """The image rows/cols a car's box can cover, or None when it is behind the camera or out of view."""
    corners = np.asarray(car.footprint.exterior.coords)[:4]
    vx, vy = pose.to_vehicle(corners[:, 0], corners[:, 1])
    if (vx - camera.x).max() <= 0.3:
        return None
    pts = np.array([[x, y, z] for x, y in zip(vx, vy, strict=True) for z in (0.0, car.height)])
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


def _ray_box(
    car: ParkedCar, pose: Pose2D, origin: tuple[float, float, float], dx: np.ndarray, dy: np.ndarray, dz: np.ndarray
) -> np.ndarray:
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
        for o, dvec, lo, hi in (
            (lox, ldx, -car.length / 2, car.length / 2),
            (loy, ldy, -car.width / 2, car.width / 2),
            (origin[2], dz, 0.0, car.height),
        ):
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
for _id, _rgb in {
    ROAD: (88, 88, 92),
    SIDEWALK: (150, 142, 140),
    TERRAIN: (92, 118, 58),
    BUILDING: (148, 126, 108),
    SKY: (168, 196, 228),
    CAR: (60, 60, 60),
    EGO_VEHICLE: (24, 26, 30),
    BORDER: (0, 0, 0),
}.items():
    _PHOTO[_id] = _rgb


def _camera_image(
    labels: np.ndarray,
    lam_ground: np.ndarray,
    roof: np.ndarray,
    z_wall: np.ndarray,
    car_id: np.ndarray,
    cars: list[ParkedCar],
    vv: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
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


def palette_bgr(labels: np.ndarray) -> np.ndarray:
    """The Cityscapes colour image of labelIds, in OpenCV's channel order for writing."""
    return cv2.cvtColor(colorize(labels), cv2.COLOR_RGB2BGR)
