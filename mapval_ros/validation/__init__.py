"""The ROS-free validation core: a segmentation against the map in the bird's-eye view, one frame at a time.

:class:`CameraModel` (calibration, projection) and :class:`BevGrid` (the ground
grid) set up the warp; :class:`FrameValidator` warps a label image, rasterises the
map at the vehicle's pose and scores the overlay (:mod:`.metrics`), drawing
overlays when asked (:mod:`.overlay`, colours in :mod:`.palette`). The Cityscapes
label table and its encodings are :mod:`.labels`; a region of interest is a :class:`Roi`.
"""

from .bev import BevGrid
from .camera import CameraModel
from .roi import Roi
from .validator import FrameValidator, ValidationResult

__all__ = ["BevGrid", "CameraModel", "FrameValidator", "Roi", "ValidationResult"]
