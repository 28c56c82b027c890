"""What people look at first: the BEV overlay (paper CM1/CM2) and the camera-view error overlay.

BEV overlay: the segmentation in the Cityscapes palette, washed out, the map road
as a translucent black area (over the whole grid, so the map is visible beyond
the camera's view too), false positives orange red, false negatives pink red, a
10 m scale bar, the ego vehicle as a marker at its position below the grid, a
legend: the error, map and unseen colours, the washed-out colours of the labels
that cover most of the view, and the metrics; and, when the errors were
attributed to roads, the roads with the most FN and FP area named at their error
regions ("FN Wilhelminenstrasse 21 m2": OpenCV's fonts are ASCII). Camera overlay: the same error
regions drawn back onto the image pixels that show them, over the RGB image when
there is one, else over the (washed-out) segmentation colours, with the map
road's outline. Metrics are fractions everywhere (:func:`~mapval_ros.validation.metrics.metrics_text`).
"""

from __future__ import annotations

import functools
import unicodedata

import cv2
import numpy as np
import shapely

from . import palette
from .attribution import Attribution
from .bev import BevGrid, BevWarp
from .labels import LABELS, PALETTE
from .metrics import GROUND_CELL, ROAD_CELL, BevFrame, ErrorMasks, Metrics, metrics_text

#: Height of the legend strip on top of the BEV overlay, pixels: colour keys, label keys, metrics.
LEGEND_HEIGHT = 58
_KEY = 12  # side of a colour key, pixels
_SHIFT = 4
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_CODE_MAP, _CODE_FP, _CODE_FN = 1, 2, 3
_LIGHT_PALETTE = palette.washed_out(PALETTE)
_LIGHT_LUT = np.ascontiguousarray(_LIGHT_PALETTE.reshape(256, 1, 3))


def _cell_palette() -> tuple[np.ndarray, np.ndarray]:
    """(label id → cell code, cell code → RGB as a 3-channel ``cv2.LUT`` table) of the BEV overlay's cells.

    Codes: each label's washed-out colour, then not seen; the same again darkened by the map road
    (``code + _CODE_UNDER_MAP``: translucent black over either); the two error colours last.
    """
    ids = np.array([label.id % 256 for label in LABELS])
    code = np.zeros(256, dtype=np.uint8)
    code[ids] = np.arange(len(ids))
    base = np.vstack([_LIGHT_PALETTE[ids], [palette.NOT_VISIBLE]])
    dark = base.astype(np.float32) * np.float32(1.0 - palette.MAP_ROAD_ALPHA)
    dark += np.float32(palette.MAP_ROAD_ALPHA) * np.asarray(palette.MAP_ROAD, dtype=np.float32)
    colours = np.vstack([base, dark.astype(np.uint8), [palette.FALSE_POSITIVE], [palette.FALSE_NEGATIVE]])
    table = np.zeros((256, 1, 3), dtype=np.uint8)
    table[: len(colours), 0] = colours
    return code.reshape(256, 1), table


_CELL_CODE, _CELL_PALETTE = _cell_palette()
_CODE_NOT_SEEN = len(LABELS)
_CODE_UNDER_MAP = len(LABELS) + 1
_CODE_FP_CELL = 2 * _CODE_UNDER_MAP
_CODE_FN_CELL = _CODE_FP_CELL + 1
#: Label id (uint8, license plate at 255) → name, for the legend.
LABEL_NAMES = {label.id % 256: label.name for label in LABELS}
#: Roads named on the BEV overlay per error kind, and the least area (m²) worth a name (less is a few edge cells).
ROAD_LABELS_PER_KIND = 2
ROAD_LABEL_MIN_M2 = 1.0
_SPELLED_OUT = str.maketrans({"ß": "ss", "ẞ": "SS", "Ä": "Ae", "Ö": "Oe", "Ü": "Ue", "ä": "ae", "ö": "oe", "ü": "ue"})


def ascii_text(text: str) -> str:
    """``text`` as OpenCV's Hershey fonts can draw it: umlauts and ß spelled out, other accents dropped."""
    folded = unicodedata.normalize("NFKD", text.translate(_SPELLED_OUT))
    return "".join(c for c in folded if c.isascii() and not unicodedata.combining(c))


def _project_outline(warp: BevWarp, area: shapely.Geometry, width: int, height: int) -> list[np.ndarray]:
    """Boundaries of a vehicle-frame ground area as pixel polylines (fixed point, ``_SHIFT`` bits).

    Ground lines project to image lines, and the grid lies in front of the camera,
    so projecting the vertices is exact.
    """
    rings = shapely.get_rings(shapely.get_parts(area))
    coords, index = shapely.get_coordinates(rings, return_index=True)
    u, v, _ = warp.camera.project(np.column_stack([coords, np.zeros(len(coords))]))
    sx, sy = width / warp.image_size[0], height / warp.image_size[1]
    pix = np.column_stack([(u + 0.5) * sx - 0.5, (v + 0.5) * sy - 0.5])
    fixed = np.rint(np.clip(pix, -1e5, 1e5) * (1 << _SHIFT)).astype(np.int32)
    return np.split(fixed, np.flatnonzero(np.diff(index)) + 1)


def _keys(canvas: np.ndarray, top: int, keys: list[tuple[tuple[int, int, int], str]]) -> list[str]:
    """Colour keys with their names in one row from the left, as many as fit; the names drawn."""
    x, drawn = 6, []
    for colour, text in keys:
        width = _KEY + 4 + cv2.getTextSize(text, _FONT, 0.4, 1)[0][0]
        if x + width > canvas.shape[1] - 4:
            break
        cv2.rectangle(canvas, (x, top), (x + _KEY, top + _KEY), tuple(int(c) for c in colour), -1)
        cv2.rectangle(canvas, (x, top), (x + _KEY, top + _KEY), palette.INK, 1)
        cv2.putText(canvas, text, (x + _KEY + 4, top + _KEY - 1), _FONT, 0.4, palette.INK, 1, cv2.LINE_AA)
        drawn.append(text)
        x += width + 10
    return drawn


def legend_labels(labels: np.ndarray, visible: np.ndarray) -> list[int]:
    """Label ids seen in the view, most cells first: the ones the legend keys, as many as fit."""
    counts = cv2.calcHist([labels], [0], visible.view(np.uint8), [256], [0, 256]).ravel()
    order = np.argsort(-counts, kind="stable")
    seen: list[int] = order[counts[order] > 0].tolist()
    return seen


@functools.lru_cache(maxsize=64)
def _legend_keys(width: int, label_ids: tuple[int, ...]) -> np.ndarray:
    """The legend strip but the metrics: its text costs more than the rest of the overlay, and a
    stream's frames show the same labels in the same order again and again, so it is drawn once."""
    strip = np.empty((LEGEND_HEIGHT, width, 3), dtype=np.uint8)
    strip[:] = palette.LEGEND_BACKGROUND
    _keys(
        strip,
        5,
        [
            (palette.FALSE_POSITIVE, "FP"),
            (palette.FALSE_NEGATIVE, "FN"),
            (palette.MAP_ROAD_KEY, "map road"),
            (palette.NOT_VISIBLE, "not seen"),
        ],
    )
    _keys(strip, 23, [(_LIGHT_PALETTE[i], LABEL_NAMES[i]) for i in label_ids])
    strip.flags.writeable = False
    return strip


def _legend(canvas: np.ndarray, metrics: Metrics | None, label_ids: list[int]) -> None:
    """Top strip, dark on light: error, map and unseen keys; the labels' washed-out colours; the metrics."""
    canvas[:LEGEND_HEIGHT] = _legend_keys(canvas.shape[1], tuple(label_ids))
    if metrics is not None:
        cv2.putText(
            canvas,
            metrics_text(metrics.ios, metrics.iom, metrics.dice),
            (6, 52),
            _FONT,
            0.4,
            palette.INK,
            1,
            cv2.LINE_AA,
        )


def _road_labels(body: np.ndarray, attribution: Attribution, scale: int) -> None:
    """The roads with the most FN and FP area, named at the mean position of their error cells, on a light box."""
    height, width = body.shape[:2]
    top = ROAD_LABELS_PER_KIND
    for kind, roads in (("FN", attribution.top_fn(top)), ("FP", attribution.top_fp(top))):
        for road in roads:
            area, at = (road.fn_m2, road.fn_at) if kind == "FN" else (road.fp_m2, road.fp_at)
            if area < ROAD_LABEL_MIN_M2 or at is None:  # no position: an attribution made without positions
                continue
            name = road.name or ("off-map" if road.off_map else f"way {road.way_id}")
            text = f"{kind} {ascii_text(name)} {area:.0f} m2"
            (tw, th), base = cv2.getTextSize(text, _FONT, 0.4, 1)
            x = int(np.clip((at[1] + 0.5) * scale - tw / 2, 2, max(2, width - tw - 2)))
            y = int(np.clip((at[0] + 0.5) * scale + th / 2, th + 2, height - base - 2))
            cv2.rectangle(body, (x - 2, y - th - 2), (x + tw + 2, y + base + 1), palette.LEGEND_BACKGROUND, -1)
            cv2.putText(body, text, (x, y), _FONT, 0.4, palette.INK, 1, cv2.LINE_AA)


def bev_overlay(
    frame: BevFrame,
    map_road: np.ndarray,
    errors: ErrorMasks,
    grid: BevGrid,
    visible: np.ndarray,
    metrics: Metrics | None = None,
    scale: int = 2,
    attribution: Attribution | None = None,
) -> np.ndarray:
    """The BEV overlay as an RGB image (forward up), ``scale`` screen pixels per cell, legend on top;
    with ``attribution`` the roads the errors are on named over them.

    Each cell gets an index into :data:`_CELL_PALETTE` (its label's washed-out colour, or not seen;
    darkened where the map road is; or an error colour), with whole-array steps on the small grid;
    one nearest-neighbour resize and one table lookup then paint the enlarged body, so no colour is
    written per cell and channel.
    """
    codes = cv2.LUT(frame.labels, _CELL_CODE)
    np.copyto(codes, _CODE_NOT_SEEN, where=~visible)
    np.add(codes, _CODE_UNDER_MAP, out=codes, where=map_road)
    np.copyto(codes, _CODE_FP_CELL, where=errors.fp)
    np.copyto(codes, _CODE_FN_CELL, where=errors.fn)
    rows, cols = grid.shape
    ego_margin = max(12, int(round(min(grid.x_min, 3.0) / grid.cell * scale)))
    # Legend and body are painted whole below; only the ego margin is filled (np.full with a colour
    # broadcasts three values at a time over the whole canvas: a third of the overlay's time).
    canvas = np.empty((LEGEND_HEIGHT + rows * scale + ego_margin, cols * scale, 3), dtype=np.uint8)
    canvas[LEGEND_HEIGHT + rows * scale :] = palette.NOT_VISIBLE
    body = canvas[LEGEND_HEIGHT : LEGEND_HEIGHT + rows * scale]
    big = cv2.resize(codes, (cols * scale, rows * scale), interpolation=cv2.INTER_NEAREST)
    cv2.LUT(cv2.merge([big, big, big]), _CELL_PALETTE, dst=body)
    for mask in (errors.fp, errors.fn):  # a dark edge keeps the error regions apart from similar labels
        if mask.any():
            big = cv2.resize(mask.view(np.uint8), (cols * scale, rows * scale), interpolation=cv2.INTER_NEAREST)
            contours, _ = cv2.findContours(big, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
            cv2.drawContours(body, contours, -1, palette.INK, 1)
    if attribution is not None:
        _road_labels(body, attribution, scale)
    _legend(canvas, metrics, legend_labels(frame.labels, visible))
    px_per_m = scale / grid.cell
    # Ego marker: a triangle at (x = 0, y = 0) pointing forward, clamped into the bottom margin.
    col0 = (grid.half_width / grid.cell) * scale
    base_y = canvas.shape[0] - 2
    tip_y = canvas.shape[0] - ego_margin + 1
    half = max(4, int(0.9 * px_per_m))
    tri = np.array([[col0, tip_y], [col0 - half, base_y], [col0 + half, base_y]], dtype=np.int32)
    cv2.fillConvexPoly(canvas, tri, palette.INK, cv2.LINE_AA)
    # Scale bar: 10 m along the bottom-left of the grid.
    bar = int(round(10.0 * px_per_m))
    y_bar = LEGEND_HEIGHT + rows * scale - 8
    cv2.line(canvas, (8, y_bar), (8 + bar, y_bar), palette.INK, 2)
    for end in (8, 8 + bar):
        cv2.line(canvas, (end, y_bar - 4), (end, y_bar + 4), palette.INK, 2)
    cv2.putText(canvas, "10 m", (12, y_bar - 6), _FONT, 0.4, palette.INK, 1, cv2.LINE_AA)
    return canvas


def _error_pixels(
    warp: BevWarp, frame: BevFrame, labels: np.ndarray, map_road: np.ndarray, errors: ErrorMasks
) -> tuple[np.ndarray, np.ndarray]:
    """The FP and FN pixels of the camera image (uint8 masks, 255 set): a pixel is FP when it shows road and the
    ground cell it sees is FP, FN when it shows non-road ground and its cell is FN."""
    codes = np.zeros(warp.grid.shape, dtype=np.uint8)
    codes[map_road & frame.evaluated] = _CODE_MAP
    codes[errors.fp] = _CODE_FP
    codes[errors.fn] = _CODE_FN
    pixel_codes = warp.to_image(codes)
    shows = cv2.LUT(labels, frame.cell_class.view(np.uint8))  # what each pixel itself shows
    # cv2's stubs lack compare's scalar second operand, which OpenCV takes (and broadcasts) at runtime.
    fp = cv2.bitwise_and(
        cv2.compare(pixel_codes, _CODE_FP, cv2.CMP_EQ),  # type: ignore[call-overload]
        cv2.compare(shows, ROAD_CELL, cv2.CMP_EQ),  # type: ignore[call-overload]
    )
    fn = cv2.bitwise_and(
        cv2.compare(pixel_codes, _CODE_FN, cv2.CMP_EQ),  # type: ignore[call-overload]
        cv2.compare(shows, GROUND_CELL, cv2.CMP_EQ),  # type: ignore[call-overload]
    )
    return fp, fn


def _tint(out: np.ndarray, mask: np.ndarray, colour: tuple[int, int, int]) -> None:
    """Blend ``colour`` into ``out`` where ``mask`` is set; error regions are small, so only over their box."""
    x, y, w, h = cv2.boundingRect(mask)
    if w == 0:
        return
    box, where = out[y : y + h, x : x + w], mask[y : y + h, x : x + w]
    tinted = cv2.addWeighted(box, 1.0 - palette.ERROR_ALPHA, np.full_like(box, colour), palette.ERROR_ALPHA, 0.0)
    cv2.copyTo(tinted, where, box)


def camera_overlay(
    warp: BevWarp,
    frame: BevFrame,
    labels: np.ndarray,
    map_road: np.ndarray,
    errors: ErrorMasks,
    rgb: np.ndarray | None = None,
    metrics: Metrics | None = None,
    map_area: shapely.Geometry | None = None,
) -> np.ndarray:
    """FP/FN regions drawn back into the camera view (RGB, the size of ``rgb`` or of ``labels``).

    FP and FN pixels as :func:`_error_pixels` finds them; pixels outside the ROI are dimmed. ``map_area`` (the map
    road in the vehicle frame, inside the grid) is outlined in white, projected exactly.
    """
    fp, fn = _error_pixels(warp, frame, labels, map_road, errors)
    if rgb is None:
        out = cv2.LUT(cv2.merge([labels, labels, labels]), _LIGHT_LUT)
    else:
        out = np.array(rgb, dtype=np.uint8, order="C", copy=True)
    height, width = out.shape[:2]
    if (width, height) != warp.image_size:
        fp, fn = (cv2.resize(m, (width, height), interpolation=cv2.INTER_NEAREST) for m in (fp, fn))
    _tint(out, fp, palette.FALSE_POSITIVE)
    _tint(out, fn, palette.FALSE_NEGATIVE)
    if warp.roi_mask is not None:  # dim what the ROI leaves out, so nobody reads errors into it
        outside = ~warp.roi_mask
        if (width, height) != warp.image_size:
            outside = cv2.resize(outside.view(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST).view(bool)
        out[outside] = out[outside] // 2
    thickness = max(1, width // 700)
    if map_area is not None and not map_area.is_empty:
        outline = _project_outline(warp, map_area, width, height)
        cv2.polylines(out, outline, True, palette.MAP_OUTLINE, thickness, cv2.LINE_AA, _SHIFT)
    if metrics is not None:
        text = metrics_text(metrics.ios, metrics.iom, metrics.dice)
        size = max(0.4, width / 2048 * 1.2)
        (tw, th), _ = cv2.getTextSize(text, _FONT, size, thickness + 1)
        cv2.rectangle(out, (0, 0), (tw + 2 * th, 2 * th), (20, 20, 20), -1)
        cv2.putText(out, text, (th, int(1.5 * th)), _FONT, size, (255, 255, 255), thickness + 1, cv2.LINE_AA)
    return out
