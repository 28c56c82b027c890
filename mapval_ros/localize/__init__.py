"""GPS localization correction (paper Sec. III): fit the map to a reference segmentation around the GPS fix.

``grid_search`` is the paper's coarse-to-fine grid of poses on the roads;
:class:`DenseSearch` scores every translation in the radius at once by
correlation and is faster and more precise. Both return a
:class:`LocalizationResult`; ``poses.csv`` files are read and written by
:mod:`~mapval_ros.localize.poses`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .. import lazy
from .options import DEFAULT_RADIUS_M, METHODS

if TYPE_CHECKING:
    from .dense import DenseSearch, dense_search
    from .grid import grid_search
    from .result import LocalizationResult


__all__ = ["DenseSearch", "dense_search", "grid_search", "LocalizationResult", "DEFAULT_RADIUS_M", "METHODS"]

__getattr__ = lazy.exports(
    __name__,
    {
        "DenseSearch": ".dense",
        "dense_search": ".dense",
        "grid_search": ".grid",
        "LocalizationResult": ".result",
    },
)
