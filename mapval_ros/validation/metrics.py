"""IoS, IoM, dice and the error regions (paper Sec. II-B), on BEV cells.

Per cell, the warped label puts it in one of four classes:

- outside the evaluation: not in view, outside the ROI, or a label that never
  shows ground (unlabeled, ego vehicle, rectification border, out of roi);
- road (S_R);
- occluder (S_D): something that may hide the ground behind it;
- other ground: the camera sees ground that is not road.

With M_R the map's road cells: TP = S_R ∩ M_R, FP = S_R − M_R,
FN = M_R ∩ other ground (= M_R − S_R − S_D inside the evaluation), and
IoS = TP/(TP+FP), IoM = TP/(TP+FN), dice = 2TP/(2TP+FP+FN). Cells have equal
ground area, so these are area ratios. An empty denominator gives NaN and a note.

Occluder sets (``labels.OCCLUDER_SETS``): ``"ground"`` (default) counts everything
that is not flat ground as an occluder, because a label image warped to the
ground says nothing about the ground behind anything standing up (a building
corner smears over the side street behind it); ``"paper"`` is the paper's list
(vehicles, humans, vegetation) and turns such smears into false negatives.

Map-edge tolerance (:class:`EdgeTolerance`, ``edge_tolerance`` in metres, 0 by
default: the paper's metrics): a real map's road edge is off by its own error
(a way drawn 0.8 m beside the road, a width 25 % wrong), so a perfect
segmentation meets every road as a strip of FP on one side and FN on the other,
and thresholds calibrated on clean ground truth must sit below those strips.
With tolerance r, FP cells within r of a map road cell and FN cells within r of
a map non-road cell are not counted (TP is unchanged): IoS = TP/(TP+FP'),
IoM = TP/(TP+FN'), dice = 2TP/(2TP+FP'+FN'), the boundary tolerance of
segmentation benchmarks. Its cost: a real segmentation error narrower than r
along a mapped road's edge is not seen (a wider one loses r of its width).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from .labels import NEVER_GROUND, ROAD_LABELS, occluder_table

OUTSIDE, ROAD_CELL, OCCLUDER_CELL, GROUND_CELL = 0, 1, 2, 3


def cell_class_table(occluders: str = "ground") -> np.ndarray:
    """Label id → cell class (``OUTSIDE``, ``ROAD_CELL``, ``OCCLUDER_CELL``, ``GROUND_CELL``), uint8[256].

    Under the paper's set, labels that are neither flat ground nor occluders (building,
    pole, sky, ...) count as ground that is not road, as the paper's formulas have it.
    """
    occluder = occluder_table(occluders)
    table = np.full(256, GROUND_CELL, dtype=np.uint8)
    table[occluder] = OCCLUDER_CELL
    table[ROAD_LABELS] = ROAD_CELL
    table[NEVER_GROUND] = OUTSIDE
    table.flags.writeable = False
    return table


def metrics_text(ios: float, iom: float, dice: float) -> str:
    """IoS, IoM and dice as every text shows them (node status, overlays, demo): fractions to 3 decimals, as the
    parameters' thresholds are written."""
    return f"IoS {ios:.3f}, IoM {iom:.3f}, dice {dice:.3f}"


@dataclass(frozen=True)
class Metrics:
    """Validation metrics of one frame. Counts are BEV cells; areas are m²."""

    ios: float
    iom: float
    dice: float
    tp_cells: int
    fp_cells: int
    fn_cells: int
    map_cells: int
    occluded_map_cells: int
    visible_ground_cells: int
    cell_area: float
    note: str = ""

    @property
    def road_cells(self) -> int:
        """TP + FP: road cells of the segmentation counted (|S_R| inside the evaluation without edge tolerance)."""
        return self.tp_cells + self.fp_cells

    @property
    def tp_area_m2(self) -> float:
        return self.tp_cells * self.cell_area

    @property
    def fp_area_m2(self) -> float:
        return self.fp_cells * self.cell_area

    @property
    def fn_area_m2(self) -> float:
        return self.fn_cells * self.cell_area

    @property
    def visible_area_m2(self) -> float:
        """Ground the camera sees in the field of view: cells inside the evaluation, not occluded."""
        return self.visible_ground_cells * self.cell_area

    @classmethod
    def from_counts(
        cls,
        tp: int,
        fp: int,
        fn: int,
        map_cells: int,
        occluded_map_cells: int,
        visible_ground_cells: int,
        cell_area: float,
    ) -> Metrics:
        notes = []
        ios = tp / (tp + fp) if tp + fp else math.nan
        if not tp + fp:
            notes.append("IoS undefined: no road in the segmentation's field of view")
        iom = tp / (tp + fn) if tp + fn else math.nan
        if not tp + fn:
            notes.append("IoM undefined: no unoccluded map road in the field of view")
        dice = 2 * tp / (2 * tp + fp + fn) if tp + fp + fn else math.nan
        if not tp + fp + fn:
            notes.append("dice undefined: no road in the segmentation or the map")
        return cls(
            ios,
            iom,
            dice,
            int(tp),
            int(fp),
            int(fn),
            int(map_cells),
            int(occluded_map_cells),
            int(visible_ground_cells),
            float(cell_area),
            "; ".join(notes),
        )


@dataclass(frozen=True)
class EdgeBands:
    """A map raster grown and shrunk by the edge tolerance: FP counts outside ``grown``, FN inside ``shrunk``."""

    grown: np.ndarray
    shrunk: np.ndarray


class EdgeTolerance:
    """The map-edge tolerance of ``tolerance_m`` metres on a grid of ``cell`` metres (module docstring).

    A cell is within r of another when their centres are at most r apart: the structuring element is the disk
    of radius r/cell cells. The grid's border is no map edge (OpenCV's default border grows and shrinks
    nothing), so a road leaving the grid keeps its FN. Scratch buffers are kept: one thread at a time.
    """

    def __init__(self, tolerance_m: float, cell: float) -> None:
        if not (math.isfinite(tolerance_m) and tolerance_m > 0.0):
            raise ValueError(f"edge tolerance must be finite and > 0 m, got {tolerance_m}")
        radius = tolerance_m / cell
        k = int(math.floor(radius + 1e-9))
        offsets = np.arange(-k, k + 1)
        self.kernel = (offsets[:, None] ** 2 + offsets[None, :] ** 2 <= radius**2 + 1e-9).astype(np.uint8)
        self._grown: np.ndarray | None = None
        self._shrunk: np.ndarray | None = None

    def bands(self, map_road: np.ndarray) -> EdgeBands:
        """The bands of a map raster (bool, grid shape), in this object's buffers (valid until the next call)."""
        if self._grown is None or self._grown.shape != map_road.shape:
            self._grown = np.empty(map_road.shape, dtype=np.uint8)
            self._shrunk = np.empty(map_road.shape, dtype=np.uint8)
        assert self._shrunk is not None
        road = np.ascontiguousarray(map_road).view(np.uint8)
        cv2.dilate(road, self.kernel, dst=self._grown)
        cv2.erode(road, self.kernel, dst=self._shrunk)
        return EdgeBands(self._grown.view(bool), self._shrunk.view(bool))


@dataclass(frozen=True)
class ErrorMasks:
    """Per-cell TP, FP and FN regions (bool, grid shape)."""

    tp: np.ndarray
    fp: np.ndarray
    fn: np.ndarray


class BevFrame:
    """One frame's segmentation in the BEV, classified once, scored against any map raster.

    The localization search scores many map rasters (candidate poses) against the
    same frame; this object holds what does not change between them.
    """

    def __init__(self, labels: np.ndarray, cell_class: np.ndarray, cell_area: float) -> None:
        #: Warped labelIds per cell (0 outside the view).
        self.labels = labels
        #: Label id → cell class table this frame was classified with.
        self.cell_class = cell_class
        #: Cell classes (``OUTSIDE``, ``ROAD_CELL``, ``OCCLUDER_CELL``, ``GROUND_CELL``).
        self.classes = cast(NDArray[np.uint8], cv2.LUT(labels, cell_class))  # a third of np.take's time
        self.road = self.classes == ROAD_CELL
        self.occluder = self.classes == OCCLUDER_CELL
        #: Cells where a map road counts (TP or FN): road or other ground (the odd classes).
        self.unoccluded = (self.classes & 1).view(bool)
        self.evaluated = self.classes != OUTSIDE
        self.cell_area = float(cell_area)
        self.road_cells = int(np.count_nonzero(self.road))
        self.visible_ground_cells = int(np.count_nonzero(self.unoccluded))
        self._scratch = np.empty(labels.shape, dtype=bool)

    def _count_and(self, a: np.ndarray, b: np.ndarray) -> int:
        return int(np.count_nonzero(np.logical_and(a, b, out=self._scratch)))

    def score(self, map_road: np.ndarray, bands: EdgeBands | None = None) -> Metrics:
        """Metrics of a map raster (bool, grid shape; cells outside the view are ignored); with ``bands``
        (:meth:`EdgeTolerance.bands` of the same raster) the error cells within the tolerance are not counted."""
        tp = self._count_and(map_road, self.road)
        unoccluded_map = self._count_and(map_road, self.unoccluded)
        occluded_map = self._count_and(map_road, self.occluder)
        if bands is None:
            fp, fn = self.road_cells - tp, unoccluded_map - tp
        else:
            fp = self.road_cells - self._count_and(bands.grown, self.road)
            fn = self._count_and(bands.shrunk, self.unoccluded) - self._count_and(bands.shrunk, self.road)
        return Metrics.from_counts(
            tp,
            fp,
            fn,
            unoccluded_map + occluded_map,
            occluded_map,
            self.visible_ground_cells,
            self.cell_area,
        )

    def dice(self, map_road: np.ndarray) -> float:
        """Only dice (the localization's score): two counts; NaN when neither has road."""
        tp = self._count_and(map_road, self.road)
        denominator = self.road_cells + self._count_and(map_road, self.unoccluded)
        return 2.0 * tp / denominator if denominator else math.nan

    def errors(self, map_road: np.ndarray, bands: EdgeBands | None = None) -> ErrorMasks:
        """TP, FP and FN cells (new arrays); with ``bands`` those :meth:`score` counts with them."""
        tp = np.logical_and(self.road, map_road)
        fp = np.logical_and(self.road, np.logical_not(map_road if bands is None else bands.grown))
        fn = np.logical_and(self.unoccluded, map_road if bands is None else bands.shrunk)
        np.logical_and(fn, np.logical_not(self.road), out=fn)
        return ErrorMasks(tp, fp, fn)
