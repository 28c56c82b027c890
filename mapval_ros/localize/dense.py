"""A dense localization search: every translation in the radius at once, by template matching.

For a fixed heading, moving the vehicle by (dx, dy) in its own frame moves the
map under the BEV grid by whole cells when the shift is whole cells. With the map
rasterised once into a grid larger than the BEV by the search radius (M), the
validator's counts for every shift are two cross-correlations::

    TP(shift)         = corr(S_R, M)(shift)
    |M ∩ V ∩ ¬S_D|    = corr(V·¬S_D, M)(shift)
    dice(shift)       = 2·TP / (|S_R| + |M ∩ V ∩ ¬S_D|)

exactly :meth:`~mapval_ros.validation.metrics.BevFrame.dice` at the shifted pose (the test
checks it cell for cell). Coarse to fine:

1. Headings: the GPS heading and each road direction within
   :data:`ROAD_HEADING_WINDOW_DEG` of it, each ± :data:`HEADING_SPAN_DEG` in
   :data:`HEADING_STEP_DEG` steps (the GPS heading is wrong too; a vehicle
   follows its road).
2. Coarse: the BEV masks summed over :data:`COARSE`² blocks against the map
   rasterised at block centres, the whole radius for every heading; the
   correlations by ``cv2.dft`` with the template spectra computed once per frame
   (cheaper than two ``cv2.matchTemplate`` calls per heading).
3. Fine: full resolution in a window of a coarse cell either way around two
   hypotheses, climbing the heading in :data:`FINE_HEADING_STEP_DEG` steps: the
   best coarse candidate and, among those within :data:`EQUAL_DICE` of it, the one
   nearest the GPS pose (a straight road does not fix the position along it: the
   smallest correction that fits as well is the most likely one).
4. Sub-cell: a parabola through the best fine score and its neighbours, in each
   axis and in heading; kept if the validator scores it at least as high (on a
   plateau of equal scores, where whole-cell shifts cannot tell, the vertex is its middle).

The GPS pose stands unless a pose beats it by :data:`MIN_GAIN`, so the dice
after is never below the dice before and a correct pose is not moved.
"""

from __future__ import annotations

import math
from time import perf_counter

import numpy as np

from ..geo import GeoPose
from ..map.tile import MapTile
from ..validation.bev import BevGrid
from ..validation.fov import FovRasterizer
from ..validation.metrics import BevFrame
from ..validation.validator import FrameValidator
from .correlation import Correlator, parabola_vertex, rotate_about
from .result import LocalizationResult
from .search import DEFAULT_RADIUS_M, SearchArea, confidence, dice_at, finish, precheck, road_yaw_near, wrap

METHOD = "dense"
#: Coarse cells are COARSE × COARSE BEV cells (0.4 m at the default 0.2 m): 16× less correlation work.
COARSE = 2
HEADING_SPAN_DEG = 2.0
HEADING_STEP_DEG = 2.0
ROAD_HEADING_WINDOW_DEG = 15.0
FINE_HEADING_STEP_DEG = 0.5
#: Dice differences below this are discretisation noise (a BEV with ~5000 road cells changes by 0.002 for ~5
#: cells): among fits this close the one nearest the GPS pose is taken, and the GPS pose is kept unless beaten.
EQUAL_DICE = 0.002
#: The GPS pose is kept unless a pose beats its dice by this much: smaller gains are within what the scene
#: and the map disagree by anyway (generated scenes at their true pose have up to 0.007 to gain 0.4 m away).
MIN_GAIN = 0.01
#: Metres of position change one radian of heading change counts as when choosing the nearest of equal fits.
HEADING_LEVER_M = 20.0
#: At most this many fine heading steps away from a coarse peak's heading.
MAX_HEADING_CLIMB = 4


class DenseSearch:
    """The dense search for one validator and radius; rasters and tables are built once and reused."""

    def __init__(self, validator: FrameValidator, radius: float = DEFAULT_RADIUS_M) -> None:
        self.validator = validator
        self.radius = float(radius)
        grid = validator.grid
        cell = grid.cell
        rows, cols = grid.shape
        # Margin in fine cells, a multiple of COARSE so that the zero shift is a coarse cell.
        self.margin = COARSE * math.ceil(self.radius / (cell * COARSE))
        pad = self.margin * cell
        # The template is padded with zero rows/cols at the bottom/right to whole coarse blocks; the coarse map
        # grid has one cell per block of the (padded) grid larger than the BEV by the margin. A symmetric
        # BevGrid cannot be off-centre, so an odd column count is met by rasterising at a pose moved sideways.
        self._pad = (-rows % COARSE, -cols % COARSE)
        coarse_cell = cell * COARSE
        rows_c = (rows + 2 * self.margin + self._pad[0]) // COARSE
        cols_c = (cols + 2 * self.margin + self._pad[1]) // COARSE
        x_max = grid.x_max + pad
        self.coarse = FovRasterizer(
            BevGrid(x_max - rows_c * coarse_cell, x_max, 0.5 * cols_c * coarse_cell, coarse_cell)
        )
        self._coarse_left = grid.half_width + pad - 0.5 * cols_c * coarse_cell
        self._template_shape = ((rows + self._pad[0]) // COARSE, (cols + self._pad[1]) // COARSE)
        self._block_buf = np.zeros((rows + self._pad[0], cols + self._pad[1]), dtype=np.uint8)  # the pad stays 0
        self._coarse_dft = Correlator((rows_c, cols_c), self._template_shape)
        self.window_cells = COARSE + 1
        window = self.window_cells * cell
        self.window = FovRasterizer(BevGrid(grid.x_min - window, grid.x_max + window, grid.half_width + window, cell))
        self._fine_dft = Correlator(self.window.grid.shape, grid.shape, rows_out_only=True)
        # Coarse shift (row, col) → vehicle-frame shift (forward, left) metres, and the circle of the radius.
        n = 2 * self.margin // COARSE + 1
        steps = (self.margin - COARSE * np.arange(n)) * cell
        self.shift_x = np.broadcast_to(steps[:, None], (n, n))
        self.shift_y = np.broadcast_to(steps[None, :], (n, n))
        self._distance = np.hypot(self.shift_x, self.shift_y)
        self.inside = self._distance <= self.radius + 1e-9
        self._inside_x, self._inside_y = self.shift_x[self.inside], self.shift_y[self.inside]
        self._inside_flat = np.flatnonzero(self.inside.ravel())
        self._scratch = np.empty(grid.shape, dtype=bool)
        self._centre_x, self._centre_y = (np.ascontiguousarray(a) for a in grid.centres())

    def _blocks(self, mask: np.ndarray) -> np.ndarray:
        """A BEV mask summed over COARSE × COARSE blocks (zero-padded at the bottom/right): the sum of the
        COARSE² strided views, in uint8 (at most COARSE² a block), a sixth of a float reshape-sum's time."""
        padded = self._block_buf
        padded[: mask.shape[0], : mask.shape[1]] = mask
        blocks = np.zeros(self._template_shape, dtype=np.uint8)
        for i in range(COARSE):
            for j in range(COARSE):
                blocks += padded[i::COARSE, j::COARSE]
        return blocks

    def headings(self, area: SearchArea) -> np.ndarray:
        """Candidate yaws: road directions near the GPS heading and the GPS heading, each with a span either side.

        Road directions come first and are kept exact (a vehicle mostly follows its
        road); a candidate within a quarter step of an earlier one is dropped.
        """
        seg = area.tile.segments
        bases = []
        for yaw in seg.yaw[area.segments]:
            for candidate in (float(yaw), wrap(float(yaw) + math.pi)):
                if abs(math.degrees(wrap(candidate - area.yaw))) <= ROAD_HEADING_WINDOW_DEG:
                    bases.append(wrap(candidate - area.yaw))
        bases.append(0.0)
        offsets = np.deg2rad(np.arange(-HEADING_SPAN_DEG, HEADING_SPAN_DEG + 1e-9, HEADING_STEP_DEG))
        offsets = offsets[np.argsort(np.abs(offsets), kind="stable")]
        tolerance = math.radians(HEADING_STEP_DEG / 4)
        kept: list[float] = []
        for base in bases:
            for offset in offsets:
                candidate = base + float(offset)
                if all(abs(candidate - other) > tolerance for other in kept):
                    kept.append(candidate)
        return area.yaw + np.array(kept)

    def __call__(self, frame: BevFrame, tile: MapTile, gps: GeoPose) -> LocalizationResult:
        """Correct ``gps`` with the reference BEV ``frame`` (the validator's :meth:`~FrameValidator.bev_frame`)."""
        start = perf_counter()
        area = precheck(frame, self.validator.raster, tile, gps, self.radius, METHOD)
        if isinstance(area, LocalizationResult):
            return area.with_time(perf_counter() - start)
        raster = self.validator.raster
        dice_before = dice_at(frame, raster, area, area.x, area.y, area.yaw, self._scratch)
        spectra = (
            self._fine_dft.spectrum(frame.road.view(np.uint8)),
            self._fine_dft.spectrum(frame.unoccluded.view(np.uint8)),
        )
        yaws, surfaces = self._coarse_surfaces(frame, area)
        candidates = len(yaws) * int(np.count_nonzero(self.inside))
        nearest, hypotheses = self._hypotheses(surfaces, yaws, area)

        # Fine: full resolution around each hypothesis, climbing in heading from its heading. The heading turns
        # about the centroid of the segmentation's road, not the rear axle: turning about the axle swings the far
        # road sideways, so heading and lateral position would trade off and a climb in heading alone would stall.
        pivot = (float(self._centre_x[frame.road].mean()), float(self._centre_y[frame.road].mean()))
        fine = []
        for h, i, j in hypotheses:
            c, s = math.cos(yaws[h]), math.sin(yaws[h])
            dx, dy = float(self.shift_x[i, j]), float(self.shift_y[i, j])
            fine.append(
                self._fine(
                    frame, spectra, area, area.x + c * dx - s * dy, area.y + s * dx + c * dy, float(yaws[h]), pivot
                )
            )
            candidates += fine[-1][-1]
        best_fine = max(f[0] for f in fine)
        score, x, y, yaw, (du, dv, dk), _ = next(f for f in fine if f[0] >= best_fine - EQUAL_DICE)
        # Sub-cell and sub-step: the parabola vertices, kept if the validator agrees.
        if du or dv or dk:
            c, s = math.cos(yaw), math.sin(yaw)
            cell = self.validator.grid.cell
            sx, sy, syaw = rotate_about(
                x - (c * du - s * dv) * cell,
                y - (s * du + c * dv) * cell,
                yaw,
                dk * math.radians(FINE_HEADING_STEP_DEG),
                pivot,
            )
            refined = dice_at(frame, raster, area, sx, sy, syaw, self._scratch)
            candidates += 1
            if refined >= score:  # on a plateau of equal scores the vertex is its middle
                score, x, y, yaw = refined, sx, sy, syaw
        if score < dice_before + MIN_GAIN:
            # No clearly better fit: the GPS pose stands.
            score, x, y, yaw = dice_before, area.x, area.y, area.yaw
        h, i, j = nearest
        road_yaw = road_yaw_near(area, x, y, yaw)
        margins = self._confidence(area, surfaces[h], float(yaws[h]), (i, j), road_yaw)
        result = finish(area, frame, raster, METHOD, x, y, yaw, dice_before, margins, candidates, road_yaw)
        return result.with_time(perf_counter() - start)

    def _coarse_surfaces(self, frame: BevFrame, area: SearchArea) -> tuple[np.ndarray, np.ndarray]:
        """The coarse search: the headings tried, and per heading the dice of every shift in the radius
        (-1 outside it), by correlation on the coarse grid."""
        coarse = self._coarse_dft
        road_spectrum = coarse.spectrum(self._blocks(frame.road))
        counted_spectrum = coarse.spectrum(self._blocks(frame.unoccluded))
        road_cells = float(frame.road_cells)
        yaws = self.headings(area)
        surfaces = np.empty((len(yaws),) + self.inside.shape)
        left = self._coarse_left
        poses = [(area.x - math.sin(yaw) * left, area.y + math.cos(yaw) * left, float(yaw)) for yaw in yaws]
        for h, big in enumerate(self.coarse.rasterize_poses(area.rings, poses)):
            spectrum = coarse.spectrum(big)
            tp = coarse.correlate(spectrum, road_spectrum)
            denominator = road_cells + coarse.correlate(spectrum, counted_spectrum)
            surfaces[h] = np.where(self.inside, 2.0 * tp / np.maximum(denominator, 1e-9), -1.0)
        return yaws, surfaces

    def _hypotheses(
        self, surfaces: np.ndarray, yaws: np.ndarray, area: SearchArea
    ) -> tuple[tuple[int, int, int], list[tuple[int, int, int]]]:
        """The coarse candidate nearest the GPS pose among those as good as the best, and the hypotheses the fine
        search starts from: that one, and the best where the nearest's window and heading climb do not reach it."""
        top = float(surfaces.max())
        change = self._distance[None, :, :] + HEADING_LEVER_M * np.abs(yaws - area.yaw)[:, None, None]
        flat_nearest = int(np.argmin(np.where(surfaces >= top - EQUAL_DICE, change, np.inf)))
        h, i, j = (int(v) for v in np.unravel_index(flat_nearest, surfaces.shape))
        nearest = (h, i, j)
        hypotheses = [nearest]
        bh, bi, bj = (int(v) for v in np.unravel_index(int(np.argmax(surfaces)), surfaces.shape))
        if abs(bi - i) > 1 or abs(bj - j) > 1 or abs(yaws[bh] - yaws[h]) > math.radians(HEADING_STEP_DEG) + 1e-9:
            hypotheses.append((bh, bi, bj))
        return nearest, hypotheses

    def _fine(
        self,
        frame: BevFrame,
        spectra: tuple[np.ndarray, np.ndarray],
        area: SearchArea,
        px: float,
        py: float,
        yaw: float,
        pivot: tuple[float, float],
    ) -> tuple[float, float, float, float, tuple[float, float, float], int]:
        """Full-resolution scores in a window around (px, py), climbing the heading (about ``pivot``) in fine steps.

        Returns (dice, x, y, yaw of the best cell, parabola offsets (rows, cols, heading steps), cells scored).
        """
        step = math.radians(FINE_HEADING_STEP_DEG)
        planes: dict[int, np.ndarray] = {}

        def score(steps: tuple[int, ...]) -> None:
            poses = [rotate_about(px, py, yaw, k * step, pivot) for k in steps]
            for k, big in zip(steps, self.window.rasterize_poses(area.rings, poses), strict=True):
                spectrum = self._fine_dft.spectrum(big.view(np.uint8))
                tp = self._fine_dft.correlate(spectrum, spectra[0])
                denominator = frame.road_cells + self._fine_dft.correlate(spectrum, spectra[1])
                planes[k] = 2.0 * tp / np.maximum(denominator, 1e-9)

        def plane(k: int) -> np.ndarray:
            if k not in planes:
                score((k,))
            return planes[k]

        score((-1, 0, 1))  # the climb's first step compares all three: their rasters in one fill
        k = 0
        for _ in range(MAX_HEADING_CLIMB):
            left, here, right = plane(k - 1).max(), plane(k).max(), plane(k + 1).max()
            if here >= left and here >= right:
                break
            k += 1 if right > left else -1
        best = plane(k)
        u, v = np.unravel_index(int(np.argmax(best)), best.shape)
        du = parabola_vertex(best[u - 1, v], best[u, v], best[u + 1, v]) if 0 < u < best.shape[0] - 1 else 0.0
        dv = parabola_vertex(best[u, v - 1], best[u, v], best[u, v + 1]) if 0 < v < best.shape[1] - 1 else 0.0
        dk = parabola_vertex(float(plane(k - 1).max()), float(best[u, v]), float(plane(k + 1).max()))
        cx, cy, yaw_k = rotate_about(px, py, yaw, k * step, pivot)
        c, s = math.cos(yaw_k), math.sin(yaw_k)
        cell = self.validator.grid.cell
        dx, dy = (self.window_cells - u) * cell, (self.window_cells - v) * cell
        return (
            float(best[u, v]),
            cx + c * dx - s * dy,
            cy + s * dx + c * dy,
            yaw_k,
            (du, dv, dk),
            sum(p.size for p in planes.values()),
        )

    def _confidence(
        self, area: SearchArea, surface: np.ndarray, yaw: float, chosen: tuple[int, int], road_yaw: float
    ) -> tuple[float, float, float]:
        """Margins on the coarse surface of the chosen heading, over the whole radius, around the chosen shift
        (``road_yaw``: of the road at the pose the search ends at)."""
        c, s = math.cos(yaw), math.sin(yaw)
        sx, sy = self._inside_x, self._inside_y
        xy = np.stack([area.x + c * sx - s * sy, area.y + s * sx + c * sy], axis=1)
        index = int(self._inside_flat.searchsorted(np.ravel_multi_index(chosen, surface.shape)))
        return confidence(xy, surface[self.inside], road_yaw, index)


def dense_search(
    validator: FrameValidator, frame: BevFrame, tile: MapTile, gps: GeoPose, radius: float = DEFAULT_RADIUS_M
) -> LocalizationResult:
    """One-off dense search (build a :class:`DenseSearch` once to correct many frames)."""
    return DenseSearch(validator, radius)(frame, tile, gps)
