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
        """|S_R|: road cells of the segmentation inside the evaluation."""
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

    def score(self, map_road: np.ndarray) -> Metrics:
        """Metrics of a map raster (bool, grid shape; cells outside the view are ignored)."""
        tp = self._count_and(map_road, self.road)
        unoccluded_map = self._count_and(map_road, self.unoccluded)
        occluded_map = self._count_and(map_road, self.occluder)
        return Metrics.from_counts(
            tp,
            self.road_cells - tp,
            unoccluded_map - tp,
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

    def errors(self, map_road: np.ndarray) -> ErrorMasks:
        """TP, FP and FN cells (new arrays)."""
        tp = np.logical_and(self.road, map_road)
        fp = np.logical_and(self.road, np.logical_not(map_road))
        fn = np.logical_and(self.unoccluded, map_road)
        np.logical_and(fn, np.logical_not(self.road), out=fn)
        return ErrorMasks(tp, fp, fn)
