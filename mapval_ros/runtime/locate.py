"""Where a frame is: its pose at its stamp and the map tile under it, or the reason, said in the frame's status.

A frame may overtake its fix or heading (they come on other topics), so the pose
buffer is waited on, bounded, for a sample still on its way; a tile not yet in
memory is cut at once or waited for. Both waits are counted in the status.
"""

from __future__ import annotations

import math

from ..map.coverage import no_road_near
from ..map.tile import MapTile
from .alarms import Level
from .inputs import InputMonitor
from .pose_buffer import PoseBuffer, PoseMatch
from .settings import Settings
from .status import StatusBuilder
from .tile_holder import TileHolder, TileState


def frame_pose(
    poses: PoseBuffer, inputs: InputMonitor, stamp: float, settings: Settings, status: StatusBuilder
) -> PoseMatch | None:
    """The pose match for a frame stamped ``stamp`` (s), or None after a WARN with the reason in ``status``."""
    match = poses.match(stamp)
    if match.waiting_for and settings["pose_wait_s"] > 0:  # the frame overtook its fix or heading
        waited = poses.wait_for(stamp, settings["pose_wait_s"], settings["stale_timeout_s"])
        if waited > 0:
            status.add("pose_wait_ms", 1e3 * waited)
        match = poses.match(stamp)  # samples may have come meanwhile, waited for or not
    if match.pose is not None:
        return match
    reasons = [match.reason]
    for key in match.missing:
        error = inputs.last_error(key)
        if error:
            reasons.append(f"last {key} rejected: {error}")
    status.summary(Level.WARN, "no pose for the frame: " + "; ".join(reasons))
    if math.isfinite(match.age_s):
        status.add("pose_age_s", match.age_s)
    return None


def frame_tile(tiles: TileHolder, match: PoseMatch, settings: Settings, status: StatusBuilder) -> MapTile | None:
    """The tile covering the frame's view at ``match.pose``, or None after the reason in ``status``: also when
    the map has no road within ``coverage_radius_m`` of the pose (:func:`~mapval_ros.map.coverage.no_road_near`,
    a WARN like no map coverage: the frame is not judged, so it raises no alarm)."""
    assert match.pose is not None  # frame_pose returned the match because it has a pose
    pose = match.pose
    found = tiles.tile_for(pose.lat, pose.lon, settings["tile_wait_s"])
    if found.wait_s > 0:
        status.add("tile_wait_ms", 1e3 * found.wait_s)
    if found.state != TileState.READY:
        status.summary(Level.ERROR if found.state == TileState.NO_MAP else Level.WARN, found.reason)
        return None
    assert found.tile is not None  # a READY lookup has its tile, which holds the roads of tile_reach_m around
    not_judged = no_road_near(found.tile, pose.lat, pose.lon, settings["coverage_radius_m"])
    if not_judged:
        status.summary(Level.WARN, not_judged)
        return None
    return found.tile
