"""The repair's culled (cell, segment) pairs give what every pair gives, to the bit: random towns, random poses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapval_ros.study import repair_measure
from mapval_ros.study.repair_added import EXPLAINED_M, _unexplained
from mapval_ros.study.repair_fit import JUNCTION_CLEAR_M, MARGIN_M, FrameCells, Ways
from mapval_ros.study.repair_measure import Assigned, DriveCells, _main_segment, _no_profiles, _pairs, assign, measure
from mapval_ros.study.repair_pairs import TILE_M, Batch, Tiles, cell_pairs, near_tiles
from mapval_ros.study.repair_solve import JointFit, WayFit, fit_jointly

WAYS = 24


def _town(rng: np.random.Generator) -> Ways:
    """Random crooked streets (3–12 m wide) over a 200 m square, crossing, some ending in view."""
    starts, ends, way, first, last = [], [], [], [], []
    for w in range(WAYS):
        n = int(rng.integers(2, 8))
        xy = np.cumsum(np.vstack([rng.uniform(-100, 100, 2), rng.normal(0, 25, (n - 1, 2))]), axis=0)
        starts.append(xy[:-1])
        ends.append(xy[1:])
        way.append(np.full(n - 1, w))
        first.append(np.arange(n - 1) == 0)
        last.append(np.arange(n - 1) == n - 2)
    names = np.array([f"w{w}" for w in range(WAYS)], dtype=object)
    return Ways(
        np.concatenate(starts),
        np.concatenate(ends),
        np.concatenate(way).astype(np.int64),
        np.concatenate(first),
        np.concatenate(last),
        np.arange(WAYS, dtype=np.int64),
        names,
        np.full(WAYS, "residential", dtype=object),
        rng.uniform(3.0, 12.0, WAYS),
    )


def to_drive(cells: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """The cells at ``pose``, one frame at a time (as the repair placed them before it measured all frames at once)."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([x + c * cells[:, 0] - s * cells[:, 1], y + s * cells[:, 0] + c * cells[:, 1]])


def _all_pairs(ways: Ways, segments: np.ndarray, points: np.ndarray, offset: np.ndarray) -> tuple[np.ndarray, ...]:
    """The profiles' cells measured against every segment (the repair before the pairs were culled)."""
    a, v = ways.start[segments], ways.end[segments] - ways.start[segments]
    length2 = np.maximum(np.einsum("ij,ij->i", v, v), 1e-12)
    seg_way = ways.way[segments]
    half = 0.5 * ways.width[seg_way]
    dx, dy = points[:, 0:1] - a[None, :, 0], points[:, 1:2] - a[None, :, 1]
    t_raw = (dx * v[None, :, 0] + dy * v[None, :, 1]) / length2[None, :]
    t = np.clip(t_raw, 0.0, 1.0)
    dist = np.hypot(dx - t * v[None, :, 0], dy - t * v[None, :, 1])
    signed = np.where(v[None, :, 0] * dy - v[None, :, 1] * dx >= 0, dist, -dist)
    k = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    way, lat = seg_way[k], signed[rows, k]
    outside = np.abs(signed - offset[seg_way][None, :]) - half[None, :]
    outside = np.where(t == t_raw, outside, np.maximum(outside, dist - half[None, :]))
    outside[seg_way[None, :] == way[:, None]] = np.inf
    t_k = t_raw[rows, k]
    beyond = ((t_k < 0) & ways.piece_start[segments][k]) | ((t_k > 1) & ways.piece_end[segments][k])
    keep = (np.abs(lat) <= half[k] + MARGIN_M) & ~beyond & (outside.min(axis=1) > JUNCTION_CLEAR_M)
    return way[keep], lat[keep], segments[k[keep]]


def _view(rng: np.random.Generator, share: float) -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(5.0, 40.0, 0.2) + 0.1, np.arange(-18.0, 18.0, 0.2) + 0.1)
    view = np.column_stack([xs.ravel(), ys.ravel()])
    return view[rng.random(len(view)) < share]


def _poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack([rng.uniform(-60, 60, n), rng.uniform(-60, 60, n), rng.uniform(-np.pi, np.pi, n)])


@pytest.mark.parametrize("seed", range(4))
def test_the_culled_pairs_assign_every_cell_as_all_pairs_do(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ways = _town(rng)
    frames = [FrameCells(f"f{i}", _view(rng, 0.5), _view(rng, 0.3), (0, 0, 0), (0, 0, 0), 0.2) for i in range(5)]
    poses = _poses(rng, len(frames))
    offset = rng.normal(0.0, 1.5, len(ways.ids))
    near = ways.near_mask(poses[:, 0], poses[:, 1], np.array([f.reach_m for f in frames]) + ways.reach_m)
    for kind in ("road", "ground"):
        cells = [getattr(f, kind) for f in frames]
        batch = Batch.of(cells, [getattr(f, f"{kind}_tiles") for f in frames])
        single = _pairs(ways, batch, poses, near, offset).single
        assert 0 < single < sum(len(c) for c in cells)  # cells with one pair and cells with more
        got = assign(ways, batch, poses, near, offset)
        got = Assigned(*(np.asarray(getattr(got, k))[np.argsort(got.cell)] for k in Assigned.__dataclass_fields__))
        for f, frame_cells in enumerate(cells):
            mine = got.frame == f
            pose = (float(poses[f, 0]), float(poses[f, 1]), float(poses[f, 2]))
            if not near[f].any():
                assert not mine.any()
                continue
            want = _all_pairs(ways, np.flatnonzero(near[f]), to_drive(frame_cells, pose), offset)
            assert np.array_equal(got.way[mine], want[0]) and np.array_equal(got.segment[mine], want[2])
            assert np.array_equal(got.lateral[mine], want[1])  # bit for bit
    assert len(got.way) > 0 and len(np.unique(got.frame)) > 1


@pytest.mark.parametrize("seed", range(3))
def test_the_culled_pairs_leave_unexplained_the_cells_all_pairs_do(seed: int) -> None:
    rng = np.random.default_rng(10 + seed)
    ways = _town(rng)
    n = len(ways.ids)
    fit = WayFit(
        np.ones(n, bool),
        rng.normal(0, 1.5, n),
        rng.uniform(3, 12, n),
        np.ones(n, np.int64),
        np.zeros(n),
        np.full(n, 0.01),
    )
    frames = [FrameCells(f"f{i}", _view(rng, 0.5), _view(rng, 0.0), (0, 0, 0), (0, 0, 0), 0.2) for i in range(5)]
    poses = _poses(rng, len(frames))
    outliers = np.arange(len(frames)) == 2
    joint = JointFit(fit, poses, 1.0, outliers, _no_profiles(), np.zeros(len(frames)))
    points, frame = _unexplained(frames, joint, ways, None)
    a, b = ways.moved(fit.applied_offset)
    v = b - a
    want = []
    for f in np.flatnonzero(~outliers):
        p = to_drive(frames[f].road, (float(poses[f, 0]), float(poses[f, 1]), float(poses[f, 2])))
        dx, dy = p[:, 0:1] - a[None, :, 0], p[:, 1:2] - a[None, :, 1]
        t = np.clip((dx * v[None, :, 0] + dy * v[None, :, 1]) / np.einsum("ij,ij->i", v, v)[None, :], 0.0, 1.0)
        gap = np.hypot(dx - t * v[None, :, 0], dy - t * v[None, :, 1]) - 0.5 * fit.width[ways.way][None, :]
        want.append(p[gap.min(axis=1) > EXPLAINED_M])
    assert np.array_equal(points, np.concatenate(want))  # bit for bit, frame after frame
    assert np.array_equal(frame, np.repeat(np.arange(len(want)), [len(w) for w in want]))
    assert 0 < len(points) < sum(len(frames[f].road) for f in np.flatnonzero(~outliers))


def test_a_folds_first_pass_taken_from_the_drives_is_what_measuring_the_fold_gives() -> None:
    rng = np.random.default_rng(7)
    ways = _town(rng)
    poses = _poses(rng, 6)
    frames = [
        FrameCells(f"f{i}", _view(rng, 0.5), _view(rng, 0.3), (float(x), float(y), float(yaw)), (0, 0, 0), 0.2)
        for i, (x, y, yaw) in enumerate(poses)
    ]
    drive = fit_jointly(frames, ways).first_pass
    index = np.array([1, 2, 4])
    got = drive.of_frames(index, len(frames))
    want = fit_jointly([frames[i] for i in index], ways).first_pass
    assert len(want.frame) > 0 and set(want.frame.tolist()) == {0, 1, 2}
    for field in ("frame", "way", "normal", "road_area_m2"):
        assert np.array_equal(getattr(got, field), getattr(want, field))  # bit for bit
    for field in ("low", "high", "road_cells", "valid"):
        assert np.array_equal(getattr(got.intervals, field), getattr(want.intervals, field))
    assert len(drive.frame) > len(got.frame)


def test_the_frames_measured_a_run_at_a_time_give_the_profiles_of_all_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(8)
    ways = _town(rng)
    poses = _poses(rng, 7)
    frames = [FrameCells(f"f{i}", _view(rng, 0.5), _view(rng, 0.3), (0, 0, 0), (0, 0, 0), 0.2) for i in range(7)]
    offset = rng.normal(0.0, 1.5, len(ways.ids))
    monkeypatch.setattr(repair_measure, "RUN_CELLS", 10**9)
    whole = DriveCells.of(frames)
    monkeypatch.setattr(repair_measure, "RUN_CELLS", 2 * len(frames[0].road) + len(frames[0].ground))
    runs = DriveCells.of(frames)
    assert len(whole.road) == 1 and 2 < len(runs.road) < len(frames)  # runs of one frame and of more
    want, got = measure(whole, poses, ways, offset), measure(runs, poses, ways, offset)
    assert len(want.frame) > 0 and len(np.unique(want.frame)) > 3
    for field in ("frame", "way", "normal", "road_area_m2"):
        assert np.array_equal(getattr(got, field), getattr(want, field))  # bit for bit
    for field in ("low", "high", "road_cells", "valid"):
        assert np.array_equal(getattr(got.intervals, field), getattr(want.intervals, field))


def test_a_profiles_segment_is_the_one_most_of_its_frames_cells_are_on_the_last_cells_of_equals() -> None:
    rng = np.random.default_rng(3)
    n, n_frames, n_segments = 60, 3, 6
    frame = rng.integers(0, n_frames, n)
    segment = rng.integers(0, n_segments, n)
    way = segment // 2  # two segments a way, a few cells each: their counts tie often
    cell = rng.permutation(1000)[:n]
    road = Assigned(frame, way, np.zeros(n), segment, cell)
    keys, group = np.unique(frame * 3 + way, return_inverse=True)
    got = _main_segment(road, group, len(keys), n_frames, n_segments, 1000)
    ties = 0
    for g in range(len(keys)):
        mine = np.flatnonzero(group == g)
        count = [int(np.sum((frame == frame[i]) & (segment == segment[i]))) for i in mine]
        best = max(zip(count, cell[mine], segment[mine], strict=True))  # most cells, then the last cell
        assert got[g] == best[2]
        ties += len({s for c, s in zip(count, segment[mine], strict=True) if c == best[0]}) > 1
    assert ties > 0


def test_a_frames_tiles_hold_its_cells_in_order_each_within_its_radius() -> None:
    cells = _view(np.random.default_rng(5), 0.5)
    tiles = Tiles.of(cells)
    keys, tile = np.unique(np.floor(cells / TILE_M), axis=0, return_inverse=True)
    assert np.array_equal(tiles.order, np.argsort(tile, kind="stable"))
    assert np.array_equal(tiles.tile, tile[tiles.order])
    assert np.array_equal(tiles.centre, (keys + 0.5) * TILE_M)
    far = np.hypot(*(cells - tiles.centre[tile]).T)
    assert np.array_equal(tiles.radius, [far[tile == t].max() for t in range(len(keys))])


def test_a_cells_pairs_are_its_tiles_kept_segments_the_single_cells_first() -> None:
    rng = np.random.default_rng(6)
    ways = _town(rng)
    frames = [_view(rng, 0.4) for _ in range(3)]
    batch = Batch.of(frames, [Tiles.of(c) for c in frames])
    poses = _poses(rng, len(frames))
    near = near_tiles(batch, poses, rng.random((len(frames), len(ways.way))) < 0.3, ways.start, ways.vector)
    kept = rng.random(len(near.tile)) < 0.2
    pr = cell_pairs(batch, near, kept)
    one: list[tuple[int, np.ndarray]] = []
    more: list[tuple[int, np.ndarray]] = []
    for position, tile in enumerate(batch.tile):  # the cells in tile order
        segments = near.segment[kept & (near.tile == tile)]
        if len(segments):
            (one if len(segments) == 1 else more).append((int(batch.order[position]), segments))
    want = one + more
    assert pr.single == len(one) and 0 < len(one) < len(want)
    assert np.array_equal(pr.cells, [c for c, _ in want])
    assert np.array_equal(pr.segment, np.concatenate([s for _, s in want]))
    assert np.array_equal(pr.start, np.cumsum([0] + [len(s) for _, s in want[:-1]]))
    assert np.array_equal(pr.of, np.repeat(np.arange(len(want)), [len(s) for _, s in want]))
    assert np.array_equal(pr.cell, pr.cells[pr.of])


def test_a_folds_cells_sliced_from_the_drives_are_its_own_and_measure_as_put_together(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    rng = np.random.default_rng(9)
    ways = _town(rng)
    poses = _poses(rng, 8)
    frames = [FrameCells(f"f{i}", _view(rng, 0.5), _view(rng, 0.3), (0, 0, 0), (0, 0, 0), 0.2) for i in range(8)]
    offset = rng.normal(0.0, 1.5, len(ways.ids))
    monkeypatch.setattr(repair_measure, "RUN_CELLS", 2 * len(frames[0].road) + len(frames[0].ground))
    drive = DriveCells.of(frames)
    assert 2 < len(drive.road) < len(frames)
    for start, stop in ((0, 2), (2, 3), (3, 6), (6, 8)):  # at the drive's ends, inside a run and across runs
        rest = np.r_[0:start, stop : len(frames)]
        got, want = drive.without(start, stop), DriveCells.of([frames[i] for i in rest])
        for kind in ("road", "ground"):
            cells = np.concatenate([np.column_stack([b.x, b.y]) for b in getattr(got, kind)])
            assert np.array_equal(cells, np.concatenate([getattr(frames[i], kind) for i in rest]))  # no other's
            both = zip(getattr(got, kind), got.first[:-1], got.first[1:], strict=True)
            for batch, a, b in both:  # a slice is the batch those frames make
                alone = Batch.of(
                    [getattr(frames[i], kind) for i in rest[a:b]],
                    [getattr(frames[i], f"{kind}_tiles") for i in rest[a:b]],
                )
                for field in Batch.__dataclass_fields__:
                    assert np.array_equal(getattr(batch, field), getattr(alone, field)), field
        assert np.array_equal(got.reach_m, want.reach_m) and np.array_equal(got.cell_area_m2, want.cell_area_m2)
        measured, put_together = measure(got, poses[rest], ways, offset), measure(want, poses[rest], ways, offset)
        assert len(measured.frame) > 0
        for field in ("frame", "way", "normal", "road_area_m2"):
            assert np.array_equal(getattr(measured, field), getattr(put_together, field))  # bit for bit
        for field in ("low", "high", "road_cells", "valid"):
            assert np.array_equal(getattr(measured.intervals, field), getattr(put_together.intervals, field))
