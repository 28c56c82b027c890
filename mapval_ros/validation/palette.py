"""Overlay colours, said once (paper, Fig. 2 and 4): RGB tuples; the label palette is ``labels.PALETTE``."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: False positive: road in the segmentation, not in the map.
FALSE_POSITIVE = (255, 69, 0)  # orange red
#: False negative: road in the map, not in the segmentation (and not occluded).
FALSE_NEGATIVE = (255, 20, 147)  # deep pink
#: The map road is drawn as translucent black: each colour is scaled by 1 − MAP_ROAD_ALPHA.
MAP_ROAD = (0, 0, 0)
MAP_ROAD_ALPHA = 0.45
#: The segmentation under the overlays is washed out, so that the saturated error colours stand out
#: (Cityscapes' sidewalk pink is close to the FN colour): moved this far toward its own grey ...
SEGMENTATION_DESATURATE = 0.5
#: ... then this far toward white.
SEGMENTATION_LIGHTEN = 0.45
#: Error regions over the camera image keep a little of the image underneath.
ERROR_ALPHA = 0.7
#: BEV cells the camera does not see.
NOT_VISIBLE = (235, 235, 235)
#: Map road outline, scale bar, ego marker and text.
MAP_OUTLINE = (255, 255, 255)
INK = (20, 20, 20)
#: The legend strip, and its key for the map road: the translucent black over a mid grey.
LEGEND_BACKGROUND = (250, 250, 250)
MAP_ROAD_KEY = (90, 90, 90)


def washed_out(rgb: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Segmentation colours (..., 3) as drawn under the error regions: desaturated, then lightened (uint8)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    grey = rgb @ np.array([0.299, 0.587, 0.114])
    muted = rgb + SEGMENTATION_DESATURATE * (grey[..., None] - rgb)
    washed: NDArray[np.uint8] = (muted * (1.0 - SEGMENTATION_LIGHTEN) + 255.0 * SEGMENTATION_LIGHTEN).astype(np.uint8)
    return washed
