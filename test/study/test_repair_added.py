"""The roads the map lacks are added only from frames the fit placed well enough (:func:`.repair_added.placed`).

A made-up town: two mapped streets crossing at the origin, and a service road 80 m north the map lacks. Frames at the
crossing are held in both directions by their profiles; one down the east-west street only across it; two frames on
the service road see no mapped way at all and stand at their GPS fixes, both 4 m north of where they are.
"""

from __future__ import annotations

import math

import numpy as np

from mapval_ros.study.repair_added import EXPLAINED_M, RASTER_M, _straight, find_added, placed
from mapval_ros.study.repair_fit import FrameCells, Ways
from mapval_ros.study.repair_solve import fit_jointly

#: The world's roads: (start, end, width); the first two are mapped, the third is not.
STREETS = (((-300.0, 0.0), (300.0, 0.0), 7.0), ((0.0, -300.0), (0.0, 300.0), 6.0))
SERVICE = ((60.0, 80.0), (140.0, 80.0), 4.0)
#: True poses (x, y, yaw): four at the crossing, one far down the east-west street, two on the service road.
JUNCTION = [(-22.0, 0.0, 0.0), (22.0, 0.0, math.pi), (0.0, -22.0, math.pi / 2), (0.0, 22.0, -math.pi / 2)]
STREET = [(-150.0, 0.0, 0.0)]
ON_SERVICE = [(66.0, 80.0, 0.0), (72.0, 80.0, 0.0)]
FIX_ERROR_M = 5.0
SERVICE_FIX_ERROR = (0.0, 4.0)


def _ways() -> Ways:
    start = np.array([s for s, _, _ in STREETS])
    end = np.array([e for _, e, _ in STREETS])
    n = len(STREETS)
    return Ways(
        start,
        end,
        np.arange(n, dtype=np.int64),
        np.ones(n, bool),
        np.ones(n, bool),
        np.arange(1, n + 1, dtype=np.int64),
        np.array([f"street {k}" for k in range(n)], dtype=object),
        np.full(n, "residential", dtype=object),
        np.array([w for _, _, w in STREETS]),
    )


def _on_road(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    road = np.zeros(x.shape, bool)
    for (ax, ay), (bx, by), width in (*STREETS, SERVICE):
        vx, vy = bx - ax, by - ay
        t = np.clip(((x - ax) * vx + (y - ay) * vy) / (vx * vx + vy * vy), 0.0, 1.0)
        road |= np.hypot(x - ax - t * vx, y - ay - t * vy) <= width / 2
    return road


def _frame(
    name: str, true: tuple[float, float, float], pose: tuple[float, float], gps: tuple[float, float]
) -> FrameCells:
    """The BEV view (5–40 m ahead, 18 m to each side, 0.2 m cells) at the ``true`` pose; the fitted pose starts at
    ``pose``, the fix at ``gps`` (both with the true heading)."""
    xs, ys = np.meshgrid(np.arange(5.0, 40.0, 0.2) + 0.1, np.arange(-18.0, 18.0, 0.2) + 0.1)
    vx, vy = xs.ravel(), ys.ravel()
    c, s = math.cos(true[2]), math.sin(true[2])
    road = _on_road(true[0] + c * vx - s * vy, true[1] + s * vx + c * vy)
    cells = np.column_stack([vx, vy])
    return FrameCells(name, cells[road], cells[~road], (*pose, true[2]), (*gps, true[2]), 0.2)


def _drive(precise: bool) -> list[FrameCells]:
    """The frames: corrected to their true poses where a mapped way is in view, else at their fixes; with ``precise``
    every frame at its true pose, which is its fix (``--poses``)."""
    rng = np.random.default_rng(3)
    frames = []
    for k, true in enumerate(JUNCTION + STREET + ON_SERVICE):
        error = rng.normal(0.0, FIX_ERROR_M, 2) if k < len(JUNCTION + STREET) else np.array(SERVICE_FIX_ERROR)
        fix = (true[0], true[1]) if precise else (true[0] + float(error[0]), true[1] + float(error[1]))
        seen_by_map = k < len(JUNCTION + STREET)
        pose = (true[0], true[1]) if seen_by_map or precise else fix
        frames.append(_frame(f"f{k}", true, pose, fix))
    return frames


def test_frames_at_their_gps_fixes_add_no_road_where_they_see_one_the_map_lacks() -> None:
    frames, ways = _drive(precise=False), _ways()
    fit = fit_jointly(frames, ways)
    assert fit.gps_sigma_m > EXPLAINED_M  # the fixes are 5 m off, and the fit says so
    sigma = fit.position_sigma_m
    junction, street, service = np.split(np.arange(len(frames)), [len(JUNCTION), len(JUNCTION + STREET)])
    assert (sigma[junction] < EXPLAINED_M).all()  # held in both directions by the two streets' profiles
    assert sigma[street] > EXPLAINED_M  # held across its street, along it by its fix alone
    assert (sigma[service] == fit.gps_sigma_m).all()  # no mapped way in view: where its fix put it
    assert placed(fit).tolist() == [True] * len(JUNCTION) + [False] * (len(STREET) + len(ON_SERVICE))
    assert find_added(frames, fit, ways, None) == []


def test_the_same_frames_at_precise_poses_add_the_road_where_it_is() -> None:
    frames, ways = _drive(precise=True), _ways()
    fit = fit_jointly(frames, ways, pose_sigma=0.05)
    assert placed(fit).all()
    (road,) = find_added(frames, fit, ways, None)
    assert road.frames == len(ON_SERVICE)
    (ax, ay), (bx, by), _ = SERVICE
    assert abs(road.start[1] - ay) < 0.3 and abs(road.end[1] - by) < 0.3  # on the service road's line
    assert abs(road.width - SERVICE[2]) <= 2 * RASTER_M  # its area over its length, on the raster


#: Two frames at the service road's ends, facing each other: each sees 35 m of it, and the two share 10 m.
FACING = [(61.0, 80.0, 0.0), (131.0, 80.0, math.pi)]


def _precise(service: list[tuple[float, float, float]]) -> list[FrameCells]:
    """The junction's frames and ``service``'s, each at its true pose, which is its fix."""
    return [_frame(f"f{k}", true, true[:2], true[:2]) for k, true in enumerate(JUNCTION + service)]


def test_a_road_two_frames_confirm_is_added_over_all_they_saw_of_it() -> None:
    frames, ways = _precise(FACING), _ways()
    (road,) = find_added(frames, fit_jointly(frames, ways, pose_sigma=0.05), ways, None)
    assert road.frames == len(FACING)
    xs = sorted((road.start[0], road.end[0]))
    # From 5 m ahead of the first frame to 5 m ahead of the second, not only the 10 m the two share.
    assert abs(xs[0] - (FACING[0][0] + 5.0)) <= 2 * RASTER_M and abs(xs[1] - (FACING[1][0] - 5.0)) <= 2 * RASTER_M
    assert abs(road.start[1] - SERVICE[0][1]) < 0.3 and abs(road.end[1] - SERVICE[1][1]) < 0.3
    assert abs(road.width - SERVICE[2]) <= 2 * RASTER_M


def test_what_one_frame_alone_saw_of_a_road_adds_nothing() -> None:
    frames, ways = _precise(FACING[:1]), _ways()
    fit = fit_jointly(frames, ways, pose_sigma=0.05)
    assert placed(fit).all()
    assert find_added(frames, fit, ways, None) == []


def test_a_patch_beside_the_road_neither_stretches_nor_widens_it() -> None:
    """A 30 m × 4 m road's cells and, 10 m beside it, a 5 m × 5 m yard in the same region: the road stays 30 m
    along x, 4 m wide (the yard counts in the area seen, not in the road)."""
    centres = np.arange(0.0, 30.0, RASTER_M) + RASTER_M / 2, np.arange(-2.0, 2.0, RASTER_M) + RASTER_M / 2
    road = np.column_stack([g.ravel() for g in np.meshgrid(*centres)])
    yard = np.column_stack([g.ravel() for g in np.meshgrid(np.arange(10.0, 15.0, RASTER_M), np.arange(8, 13, 0.5))])
    xy = np.vstack([road, yard])
    added = _straight(xy, len(xy) * RASTER_M**2, 2)
    assert added is not None
    xs = sorted((added.start[0], added.end[0]))
    assert abs(xs[0]) <= RASTER_M and abs(xs[1] - 30.0) <= RASTER_M
    assert abs(added.width - 4.0) <= RASTER_M
    assert added.area_m2 == len(xy) * RASTER_M**2
