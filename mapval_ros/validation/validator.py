"""``FrameValidator``: one frame's segmentation against the map, the one code path for node, CLI and study.

Built once per (camera, image size, grid, ROI, occluder set, edge tolerance): the warp tables,
the raster's grid and the label classification table. Per frame: warp the
labels (C3), rasterise the map at the pose (M3), count (Sec. II-B), name the
roads the errors are on when asked (:mod:`~mapval_ros.validation.attribution`),
and draw overlays only when asked (CM1/CM2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from time import perf_counter
from typing import Literal, overload

import numpy as np
import shapely
import shapely.affinity

from ..errors import DatasetError
from ..geo import GeoPose
from ..map.tile import MapTile
from . import overlay as overlays
from .attribution import Attribution, RoadAttributor
from .bev import BevGrid, BevWarp
from .camera import CameraModel
from .fov import FovRasterizer
from .metrics import BevFrame, EdgeBands, EdgeTolerance, ErrorMasks, Metrics, cell_class_table
from .roi import Roi


@dataclass(frozen=True)
class Timing:
    """Wall time of one ``validate`` call per step, milliseconds."""

    warp_ms: float
    raster_ms: float
    metrics_ms: float
    attribution_ms: float
    overlay_ms: float


@dataclass(frozen=True)
class MapView:
    """The map at one pose on one tile, rasterised for a grid with its edge bands: what labels are scored against.

    Label images validated at the same pose on the same grid (a study frame's ground truth and prediction) are
    scored against one raster (:meth:`FrameValidator.map_view`) instead of each rasterising the map again.
    """

    tile: MapTile
    pose: GeoPose
    #: The pose in the tile's local metres.
    x: float
    y: float
    map_road: np.ndarray
    bands: EdgeBands | None
    grid: BevGrid
    edge_tolerance: float


@dataclass(frozen=True)
class ValidationResult:
    """Metrics, the BEV layers they came from, the error regions, timing and (if asked) the roads the errors
    are on and overlays."""

    metrics: Metrics
    frame: BevFrame
    map_road: np.ndarray
    errors: ErrorMasks
    timing: Timing
    bev_overlay: np.ndarray | None = None
    camera_overlay: np.ndarray | None = None
    attribution: Attribution | None = None


@dataclass(frozen=True)
class AttributedResult(ValidationResult):
    """A result validated with ``attribution``: the roads are there."""

    attribution: Attribution = field(kw_only=True)  # no default: always given


class FrameValidator:
    """Validates label images of one camera against map tiles.

    ``image_size`` (w, h) is the size of the label images (the camera is scaled to it
    when its calibration is for another size); ``grid`` defaults to
    :class:`~mapval_ros.validation.bev.BevGrid`'s defaults; ``roi`` limits the image;
    ``occluders`` is ``"ground"`` (default) or ``"paper"``; ``edge_tolerance`` (m, default 0: the paper's
    metrics) leaves error cells that near the map's road edge uncounted (:class:`EdgeTolerance`). The map raster
    keeps scratch buffers between calls, so one validator serves one thread at a time.
    """

    def __init__(
        self,
        camera: CameraModel,
        image_size: tuple[int, int],
        grid: BevGrid | None = None,
        roi: Roi | None = None,
        occluders: str = "ground",
        edge_tolerance: float = 0.0,
    ) -> None:
        self.grid = grid or BevGrid()
        self.warp = BevWarp(camera, image_size, self.grid, roi)
        self.camera = self.warp.camera
        self.image_size = self.warp.image_size
        self.occluders = occluders
        self.cell_class = cell_class_table(occluders)
        self.edge_tolerance = edge_tolerance
        self.edge = EdgeTolerance(edge_tolerance, self.grid.cell) if edge_tolerance else None
        self.raster = FovRasterizer(self.grid)
        self.attributor = RoadAttributor(self.grid, rings=self.raster.tile_rings)  # a tile's rings flattened once

    @property
    def visible(self) -> np.ndarray:
        """Cells that project into the image, in front of the camera, inside the ROI."""
        return self.warp.visible

    def _check(self, labels: np.ndarray) -> None:
        width, height = self.image_size
        if labels.dtype != np.uint8 or labels.shape != (height, width):
            raise DatasetError(
                f"labels must be {width}×{height} uint8 labelIds, got shape {labels.shape} {labels.dtype}"
            )

    def bev_frame(self, labels: np.ndarray) -> BevFrame:
        """Warp and classify one label image (labelIds): reusable for many map rasters."""
        self._check(labels)
        return BevFrame(self.warp.warp(labels), self.cell_class, self.grid.cell_area)

    def map_road(self, tile: MapTile, pose: GeoPose, out: np.ndarray | None = None) -> np.ndarray:
        """The map's road cells at ``pose`` (bool, grid shape)."""
        return self.raster.rasterize(tile, pose, out)

    def map_view(self, tile: MapTile, pose: GeoPose) -> MapView:
        """The map at ``pose`` for :meth:`validate` (``map_view``), here or by any validator of the same grid and edge
        tolerance; its arrays are its own (they outlive this validator's next call)."""
        return self._at_pose(tile, pose, own=True)

    def _at_pose(self, tile: MapTile, pose: GeoPose, own: bool) -> MapView:
        """The map at ``pose``; unless ``own``, its edge bands in the tolerance's scratch buffers (for one call)."""
        px, py = tile.frame.point_to_local(pose.lat, pose.lon)
        map_road = self.raster.rasterize_local(tile, px, py, pose.yaw)
        bands = self.edge.bands(map_road) if self.edge is not None else None
        if own and bands is not None:
            bands = EdgeBands(bands.grown.copy(), bands.shrunk.copy())
        return MapView(tile, pose, float(px), float(py), map_road, bands, self.grid, self.edge_tolerance)

    def map_area(self, tile: MapTile, pose: GeoPose) -> shapely.Geometry:
        """The map road inside the grid as a shapely area in the vehicle frame (for drawing, not scoring)."""
        px, py = tile.frame.point_to_local(pose.lat, pose.lon)
        footprint = self.raster.footprint(px, py, pose.yaw)
        area = tile.road_area(footprint)
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        # local → vehicle: rotate by −yaw about the vehicle position.
        return shapely.affinity.affine_transform(area, [c, s, -s, c, -(c * px + s * py), s * px - c * py])

    def attribute(self, tile: MapTile, pose: GeoPose, errors: ErrorMasks) -> Attribution:
        """The roads the errors of a plain :meth:`validate` at ``pose`` are on: what ``attribution=True`` gives,
        asked afterwards (the node names roads only for a frame whose metrics call for it)."""
        return self.attributor.attribute(tile, pose, errors.fp, errors.fn)

    def _check_view(self, view: MapView, tile: MapTile, pose: GeoPose) -> None:
        if view.tile is not tile or view.pose != pose:
            raise ValueError("the map view is of another tile or pose than the validation's")
        if view.grid != self.grid or view.edge_tolerance != self.edge_tolerance:
            raise ValueError(
                f"the map view is for the grid {view.grid} with edge tolerance {view.edge_tolerance} m, "
                f"this validator's is {self.grid} with {self.edge_tolerance} m"
            )

    @overload
    def validate(
        self,
        labels: np.ndarray | BevFrame,
        tile: MapTile,
        pose: GeoPose,
        overlay: bool = False,
        camera_overlay: bool = False,
        rgb: np.ndarray | None = None,
        *,
        attribution: Literal[True],
        map_view: MapView | None = None,
    ) -> AttributedResult: ...
    @overload
    def validate(
        self,
        labels: np.ndarray | BevFrame,
        tile: MapTile,
        pose: GeoPose,
        overlay: bool = False,
        camera_overlay: bool = False,
        rgb: np.ndarray | None = None,
        attribution: bool = False,
        map_view: MapView | None = None,
    ) -> ValidationResult: ...
    def validate(
        self,
        labels: np.ndarray | BevFrame,
        tile: MapTile,
        pose: GeoPose,
        overlay: bool = False,
        camera_overlay: bool = False,
        rgb: np.ndarray | None = None,
        attribution: bool = False,
        map_view: MapView | None = None,
    ) -> ValidationResult:
        """Validate one labelIds image at ``pose`` on ``tile``; overlays as RGB arrays when asked;
        with ``attribution`` the roads the errors are on (the BEV overlay then names them).

        ``labels`` may be the image's :meth:`bev_frame` already (a caller that scores it more than once warps it
        once); the camera overlay, drawn on the image, then cannot be asked for. ``map_view`` is the map at ``pose``
        on ``tile`` already rasterised (:meth:`map_view`), for this validator's grid and edge tolerance.
        """
        t0 = perf_counter()
        frame = labels if isinstance(labels, BevFrame) else self.bev_frame(labels)
        t1 = perf_counter()
        if map_view is None:
            map_view = self._at_pose(tile, pose, own=False)
        else:
            self._check_view(map_view, tile, pose)
        map_road, bands = map_view.map_road, map_view.bands
        t2 = perf_counter()
        metrics = frame.score(map_road, bands)
        errors = frame.errors(map_road, bands)
        t3 = perf_counter()
        roads = None
        if attribution:
            view = self.attributor.view(tile, map_view.x, map_view.y, pose.yaw)
            roads = self.attributor.attribute_view(view, errors.fp, errors.fn, positions=overlay)
        t4 = perf_counter()
        bev_image = cam_image = None
        if overlay:
            bev_image = overlays.bev_overlay(
                frame, map_road, errors, self.grid, self.warp.visible, metrics, attribution=roads
            )
        if camera_overlay:
            if isinstance(labels, BevFrame):
                raise ValueError("the camera overlay needs the label image, not its BEV frame")
            if rgb is not None and (rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8):
                raise DatasetError(f"camera image must be H×W×3 uint8 RGB, got shape {rgb.shape} {rgb.dtype}")
            cam_image = overlays.camera_overlay(
                self.warp, frame, labels, map_road, errors, rgb, metrics, self.map_area(tile, pose)
            )
        t5 = perf_counter()
        timing = Timing(1e3 * (t1 - t0), 1e3 * (t2 - t1), 1e3 * (t3 - t2), 1e3 * (t4 - t3), 1e3 * (t5 - t4))
        if roads is None:
            return ValidationResult(metrics, frame, map_road, errors, timing, bev_image, cam_image)
        return AttributedResult(metrics, frame, map_road, errors, timing, bev_image, cam_image, attribution=roads)
