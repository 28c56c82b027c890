"""The ROS-free validation core: a segmentation against the map in the bird's-eye view, one frame at a time.

:class:`CameraModel` (calibration, projection) and :class:`BevGrid` (the ground
grid) set up the warp; :class:`FrameValidator` warps a label image, rasterises the
map at the vehicle's pose and scores the overlay (:mod:`.metrics`), drawing
overlays when asked (:mod:`.overlay`, colours in :mod:`.palette`). The Cityscapes
label table and its encodings are :mod:`.labels`; a region of interest is a :class:`Roi`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .. import lazy

if TYPE_CHECKING:
    from .camera import CameraModel
    from .grid import BevGrid
    from .roi import Roi
    from .validator import FrameValidator, ValidationResult

__all__ = ["BevGrid", "CameraModel", "FrameValidator", "Roi", "ValidationResult"]

__getattr__ = lazy.exports(
    __name__,
    {
        "BevGrid": ".grid",
        "CameraModel": ".camera",
        "Roi": ".roi",
        "FrameValidator": ".validator",
        "ValidationResult": ".validator",
    },
)
