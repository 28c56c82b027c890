"""The record of one localization correction, corrected or not (and why).

A search never raises for a frame it cannot correct: a position with no road in
the search radius, a segmentation without road, or a map tile that does not
reach far enough give ``corrected=False`` with a reason, and the GPS pose as the
pose, so a caller can always validate at :attr:`LocalizationResult.pose`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ..geo import GeoPose

#: Reasons a frame is left uncorrected (the ``reason`` column of ``poses.csv``).
NO_ROAD_IN_RADIUS = "no road in the search radius"
EMPTY_SEGMENTATION = "no road in the segmentation"
TILE_TOO_SMALL = "map tile does not cover the search radius"

NAN = math.nan


@dataclass(frozen=True)
class LocalizationResult:
    """A corrected pose with what it took and how sure it is.

    ``shift_m`` is the distance from the GPS position to the corrected one;
    ``shift_along_m``/``shift_across_m`` split it along and across (to the left
    of) the road at the corrected position, whose ENU yaw is ``road_yaw``. ``confidence`` is the dice margin
    between the best candidate and the best one at least
    :data:`~mapval_ros.localize.search.NEIGHBOURHOOD_M` away from it;
    ``confidence_along``/``confidence_across`` restrict the rival to a band along
    or across the road. A straight road gives a confidence along it near 0: the
    position along it is not fixed by the segmentation, whatever the shift says.
    """

    corrected: bool
    reason: str
    method: str
    gps: GeoPose
    pose: GeoPose
    shift_m: float = NAN
    shift_along_m: float = NAN
    shift_across_m: float = NAN
    heading_change_deg: float = NAN
    dice_before: float = NAN
    dice_after: float = NAN
    confidence: float = NAN
    confidence_along: float = NAN
    confidence_across: float = NAN
    road_yaw: float = NAN
    candidates: int = 0
    time_s: float = NAN

    @classmethod
    def not_corrected(
        cls, method: str, gps: GeoPose, reason: str, dice_before: float = NAN, time_s: float = NAN
    ) -> LocalizationResult:
        """The GPS pose kept, with the reason; dice after equals dice before."""
        return cls(False, reason, method, gps, gps, 0.0, NAN, NAN, 0.0, dice_before, dice_before, time_s=time_s)

    def with_time(self, time_s: float) -> LocalizationResult:
        return replace(self, time_s=time_s)
