"""Frame poses corrected against the frame's ground truth: the pose source of ``localize`` and ``validate --correct``.

As in the paper, the reference segmentation is the ground truth (gtFine
labelIds): it should match the map up to the map's own errors, so the pose that
fits it best is the pose at which the predictions of the same frame are validated.
"""

from __future__ import annotations

import math

import numpy as np

from ..dataset import FrameRef, check_frame, read_label_png
from ..dataset.caches import MapExtent, ValidatorCache
from ..errors import DatasetError, ParameterError
from ..geo import GeoPose
from ..map.source import RoadSource
from ..map.tile_cache import REACH_MARGIN_M, TileCache
from ..validation.bev import BevGrid
from .dense import DenseSearch
from .grid import grid_search
from .result import LocalizationResult

#: The radius is bounded: beyond ~50 m the search reaches parallel streets and costs grow with its square.
MAX_RADIUS_M = 50.0


class CorrectedPoses:
    """A :class:`~mapval_ros.dataset.PoseSource`: each frame's GPS pose corrected by ``method`` within ``radius`` m.

    Results are kept per frame, so the pose and the correction's columns of one
    frame come from one search. ``tiles`` serve the map around a GPS pose and must
    reach :meth:`reach_m` (the view plus the search radius); by default a
    :class:`TileCache` (``localize``, ``validate --correct``), the study passes tiles
    on its fixed grid.
    """

    def __init__(
        self,
        source: RoadSource,
        validators: ValidatorCache,
        grid: BevGrid,
        method: str,
        radius: float,
        tiles: TileCache | None = None,
    ) -> None:
        if not (0.0 < radius <= MAX_RADIUS_M) or not math.isfinite(radius):
            raise ParameterError("search_radius", f"must be in (0, {MAX_RADIUS_M:g}] m, got {radius}")
        self.method = method
        self.radius = radius
        self.validators = validators
        reach = self.reach_m(grid, radius)
        self.tiles = tiles if tiles is not None else TileCache(source, reach_m=reach, on_grid=False)
        if self.tiles.reach_m < reach:
            raise ValueError(f"the correction's tiles reach {self.tiles.reach_m} m, it needs {reach} m")
        self.extent = MapExtent(source.bbox, self.tiles.reach_m)
        self._dense: dict[int, DenseSearch] = {}
        self.results: dict[str, LocalizationResult] = {}

    @staticmethod
    def reach_m(grid: BevGrid, radius: float) -> float:
        """How far from a GPS pose the search's tiles must hold the roads: the view, the radius and a margin."""
        return radius + grid.reach_m + REACH_MARGIN_M

    def result(self, frame: FrameRef, labels: np.ndarray | None = None) -> LocalizationResult:
        """The frame's correction; ``labels`` is its ground truth when the caller has decoded it already."""
        if frame.name in self.results:
            return self.results[frame.name]
        if frame.label_ids is None:
            raise DatasetError(f"no gtFine labelIds for {frame.name}: the correction needs the ground truth")
        check = check_frame(frame)
        gps = check.vehicle.pose
        self.extent.check(frame.name, gps)
        if labels is None:
            labels = read_label_png(frame.label_ids, "labelIds")
        validator = self.validators.get(check.camera, (labels.shape[1], labels.shape[0]))
        tile = self.tiles.around(gps)
        reference = validator.bev_frame(labels)
        if self.method == "grid":
            result = grid_search(validator, reference, tile, gps, self.radius)
        else:
            search = self._dense.get(id(validator))
            if search is None:
                search = self._dense[id(validator)] = DenseSearch(validator, self.radius)
            result = search(reference, tile, gps)
        self.results[frame.name] = result
        return result

    def pose(self, frame: FrameRef) -> GeoPose:
        return self.result(frame).pose
