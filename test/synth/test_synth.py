"""The generated town and the ray-cast scenes: well-formed map, Cityscapes geometry, truths that hold."""

import json
import math

import cv2
import numpy as np
import pytest
import shapely

from _osm import local_roads
from mapval_ros.dataset import CityscapesDataset, find_predictions, read_label_png, read_vehicle
from mapval_ros.errors import ConfigError
from mapval_ros.geo import LocalFrame
from mapval_ros.map import open_map
from mapval_ros.synth.generate import synthesize
from mapval_ros.synth.options import ErrorSpec, parse_errors, parse_size
from mapval_ros.synth.raycast import BORDER, CAR, SKY, ego_mask, render
from mapval_ros.synth.town import TOWN_LAT, TOWN_LON, town_layout, town_osm, write_town
from mapval_ros.synth.truth import read_truth
from mapval_ros.synth.world import BUILDING, GroundRaster, ParkedCar, Pose2D
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION, CameraModel
from mapval_ros.validation.labels import EGO_VEHICLE, NAME_TO_ID

ROAD, SIDEWALK, TERRAIN = NAME_TO_ID["road"], NAME_TO_ID["sidewalk"], NAME_TO_ID["terrain"]


@pytest.fixture(scope="module")
def town_map(tmp_path_factory):
    path = write_town(tmp_path_factory.mktemp("town") / "town.osm", seed=3)
    source = open_map(path)
    return path, source, source.tile(TOWN_LAT, TOWN_LON, 450.0)


def _roads(tmp_path, width=6.0, cross=False, lat=49.87, lon=8.65):
    """A 400 m north-south residential way of ``width`` m through (lat, lon) as OSM XML; with ``cross``
    also a way from 200 m west ending on it (a T-junction). Returns the tile centred on (lat, lon)."""
    points = ((0.0, -200.0), (0.0, 200.0), (-200.0, 0.0), (0.0, 0.0))
    path = local_roads(tmp_path / "roads.osm", lat, lon, points, [[1, 4, 2]] + ([[3, 4]] if cross else []), width)
    return open_map(path).tile(lat, lon, 300.0)


def _edge_column(camera, y, row):
    """Column where the ground line at vehicle-frame lateral offset ``y`` crosses image row ``row``
    (a ground line projects to an image line: interpolate between two of its points)."""
    u, v, _ = camera.project(np.array([[10.0, y, 0.0], [40.0, y, 0.0]]))
    return u[0] + (row - v[0]) * (u[1] - u[0]) / (v[1] - v[0])


def test_town_is_deterministic_and_seed_varies_it():
    assert town_osm(5) == town_osm(5)
    assert town_osm(5) != town_osm(6)


def test_town_has_the_promised_features(town_map):
    _, source, tile = town_map
    coords, ways = town_layout(3)
    tags = [t for _, t in ways]
    assert {t["highway"] for t in tags} == {"residential", "secondary", "tertiary", "service", "footway"}
    assert any("width" in t for t in tags) and any("lanes" in t and "width" not in t for t in tags)
    assert any(t.get("oneway") == "yes" for t in tags)
    assert any(t.get("junction") == "roundabout" for t in tags)
    # Streets share junction nodes: some node is used by three or more ways.
    use = np.bincount([r for refs, _ in ways for r in set(refs)])
    assert use.max() >= 3
    # The map reader sees the drivable classes but not the footway.
    assert set(tile.highway) == {"residential", "secondary", "tertiary", "service"}
    assert "footway" not in set(tile.highway)
    # The footway's middle lies in no road area.
    refs = next(r for r, t in ways if t["highway"] == "footway")
    mid = np.array(coords)[np.array(refs) - 1].mean(axis=0)
    lat, lon = LocalFrame(TOWN_LAT, TOWN_LON).to_geodetic(mid[0], mid[1])
    fx, fy = tile.to_local(lat, lon)
    assert not shapely.contains_xy(tile.road_area(), float(fx), float(fy))
    # The roundabout ring is road and its island is not.
    rx, ry = (np.array(coords)[np.array(next(r for r, t in ways if t.get("junction"))) - 1]).mean(axis=0)
    lat, lon = LocalFrame(TOWN_LAT, TOWN_LON).to_geodetic(rx, ry)
    cx, cy = tile.to_local(lat, lon)
    area = tile.road_area()
    assert not shapely.contains_xy(area, float(cx), float(cy))
    assert shapely.contains_xy(area, float(cx) + 16.0, float(cy))


def test_straight_road_width_in_the_image_matches_the_projection(tmp_path):
    """Hand-worked: a 6 m road straight ahead; the labels' road edges on a row are where the camera projects them."""
    tile = _roads(tmp_path, width=6.0)
    camera = CameraModel.from_json(EXAMPLE_CALIBRATION).scaled(1024, 512)
    # Heading north along the road, on its centre line (x = 0 in the tile frame, which is centred on the road).
    pose = Pose2D(0.0, -20.0, math.pi / 2)
    raster = GroundRaster(tile, pose.x, pose.y)
    frame = render(camera, raster, [], pose, np.random.default_rng(0))
    for row in (300, 330, 380):
        # A column is road when its centre's ray meets the road: the first and last road columns
        # are the projected road edges (y = ±3 m) rounded inward.
        left, right = _edge_column(camera, 3.0, row), _edge_column(camera, -3.0, row)
        road_cols = np.flatnonzero(frame.labels[row] == ROAD)
        assert road_cols.min() == math.ceil(left)
        assert road_cols.max() == math.floor(right)
        assert len(road_cols) == road_cols.max() - road_cols.min() + 1
        # Beside the road: sidewalk, then terrain further out.
        assert frame.labels[row, road_cols.max() + 3] == SIDEWALK
    # Sky or buildings above the horizon, no ground there.
    horizon = camera.horizon_row(camera.u0)
    above = frame.labels[: int(horizon) - 2, 8:-8]
    assert np.isin(above, (SKY, BUILDING)).all()
    # Buildings line the street: straight ahead at the horizon the far end is open (no block across the road).
    assert frame.labels[int(horizon) - 10, int(camera.u0)] == SKY
    assert (frame.labels[int(horizon) - 10, 8:100] == BUILDING).all()


def test_heading_east_sees_the_north_south_road_crossing(tmp_path):
    tile = _roads(tmp_path, width=8.0, cross=True)
    camera = CameraModel.from_json(EXAMPLE_CALIBRATION).scaled(1024, 512)
    # On the side road 15 m west of the north-south road, heading east: it crosses the view 15 m ahead.
    pose = Pose2D(-15.0, 0.0, 0.0)
    frame = render(camera, GroundRaster(tile, pose.x, pose.y), [], pose, np.random.default_rng(0))
    road = frame.labels == ROAD
    # Road pixels beside the side road (|y| > 4 m) lie on the crossing road, x in [11, 19] ahead,
    # and it crosses the whole image from left to right.
    beside = road & (np.abs(frame.ground_y) > 4.0)
    assert beside.sum() > 1000
    assert frame.ground_x[beside].min() >= 11.0 - 1e-3
    assert 18.5 < frame.ground_x[beside].max() <= 19.0 + 1e-3
    assert road.any(axis=0)[8:-8].all()
    # Beyond the crossing road, straight ahead, stands a building block's wall.
    horizon = camera.horizon_row(camera.u0)
    assert frame.labels[int(horizon) - 3, int(camera.u0)] == BUILDING


def test_parked_car_occludes_the_road_behind_it(tmp_path):
    tile = _roads(tmp_path, width=8.0)
    camera = CameraModel.from_json(EXAMPLE_CALIBRATION).scaled(512, 256)
    pose = Pose2D(0.0, -20.0, math.pi / 2)
    car = ParkedCar(x=-2.0, y=0.0, yaw=math.pi / 2, length=4.5, width=1.8, height=1.5, color=(200, 0, 0))
    raster = GroundRaster(tile, pose.x, pose.y)
    clear = render(camera, raster, [], pose, np.random.default_rng(0))
    blocked = render(camera, raster, [car], pose, np.random.default_rng(0))
    is_car = blocked.labels == CAR
    assert is_car.sum() > 100
    # Car pixels were road (or the ground behind the car) without it, and show no ground now.
    assert np.isin(clear.labels[is_car], (ROAD, SIDEWALK, TERRAIN, BUILDING, SKY)).all()
    assert not blocked.shows_ground[is_car].any()
    # The car's pixels' ground rays meet the ground beyond the car's near face (18 m - 2.25 m ahead of the origin).
    hit = blocked.ground_x[is_car]
    assert np.nanmin(hit) >= 20.0 - 2.25 - 0.05
    # The car's front face is where the camera projects its corner.
    u, v, _ = camera.project(np.array([[20.0 - 2.25, 2.0 - 0.9, 0.0]]))
    assert blocked.labels[int(v[0]) - 2, int(u[0]) - 3] == CAR
    assert blocked.labels[int(v[0]) - 2, int(u[0]) + 3] == ROAD


def test_ego_hood_and_border_as_in_cityscapes():
    hood, border = ego_mask(2048, 1024)
    # The hood covers the bottom rows in the middle and rises to under 10 % of the height.
    assert hood[-1].all() and hood[1000, 1100]
    assert not hood[: int(1024 * 0.9)].any()
    # The border is a thin band at the left, right and bottom edges.
    assert border[:, :8].all() and border[:, -8:].all() and not border[100:900, 20:2020].any()


def test_synth_dataset_layout_truths_and_noise(tmp_path):
    root = tmp_path / "ds"
    frames = synthesize(root, frames=3, seed=4, size=(512, 256), gps_noise_m=3.0, heading_noise_deg=2.0)
    ds = CityscapesDataset(root)
    refs = ds.frames("val")
    assert [r.name for r in refs] == [f.name for f in frames] == [f"darmstadt_{i:06d}_000019" for i in range(3)]
    assert all(r.image and r.label_ids and r.camera and r.vehicle for r in refs)
    labels = read_label_png(refs[0].label_ids)
    assert labels.shape == (256, 512) and labels.dtype == np.uint8
    assert {EGO_VEHICLE, BORDER, ROAD, SIDEWALK, SKY} <= set(np.unique(labels).tolist())
    colour = read_label_png(refs[0].label_ids.with_name(refs[0].name + "_gtFine_color.png"), "color")
    same = labels != EGO_VEHICLE
    same &= labels != BORDER
    assert np.array_equal(colour[same], labels[same])
    rgb = cv2.imread(str(refs[0].image))
    assert rgb.shape == (256, 512, 3) and rgb.std() > 10
    # The camera JSON is the full-size aachen calibration, as Cityscapes ships it.
    assert json.loads(refs[0].camera.read_text()) == EXAMPLE_CALIBRATION
    truth = read_truth(root)
    assert [truth[r.name]["errors"][0]["kind"] if truth[r.name]["errors"] else "none" for r in refs] == [
        "fp",
        "fn",
        "none",
    ]
    frame = LocalFrame(TOWN_LAT, TOWN_LON)
    for ref in refs:
        t = truth[ref.name]
        written = read_vehicle(ref.vehicle)
        tx, ty = frame.to_local(t["true_lat"], t["true_lon"])
        wx, wy = frame.to_local(written.lat, written.lon)
        # The vehicle JSON holds the true position plus the recorded noise, metres east and north.
        assert float(wx - tx) == pytest.approx(t["gps_error_east_m"], abs=0.01)
        assert float(wy - ty) == pytest.approx(t["gps_error_north_m"], abs=0.01)
        dh = (written.heading_deg - t["true_heading_deg"] + 180.0) % 360.0 - 180.0
        assert dh == pytest.approx(t["heading_error_deg"], abs=1e-6)
        for error in t["errors"]:
            assert 4.0 <= error["area_m2"] <= error["polygon_area_m2"]
    assert any(abs(truth[r.name]["gps_error_east_m"]) > 0.1 for r in refs)
    preds = find_predictions(root / "predictions")
    assert sorted(preds) == [r.name for r in refs]
    # The prediction differs from the truth exactly where an error was injected.
    for ref in refs:
        diff = read_label_png(preds[ref.name]) != read_label_png(ref.label_ids)
        assert diff.any() == bool(truth[ref.name]["errors"])
    # A second run into the same root merges its frames into the truth file.
    synthesize(root, frames=1, seed=9, size=(512, 256), city="bremen")
    assert sorted(read_truth(root)) == ["bremen_000000_000019"] + [r.name for r in refs]


def test_synth_is_deterministic(tmp_path):
    a = synthesize(tmp_path / "a", frames=1, seed=2, size=(256, 128))
    b = synthesize(tmp_path / "b", frames=1, seed=2, size=(256, 128))
    assert a[0].true_lat == b[0].true_lat and a[0].errors == b[0].errors
    name = a[0].name
    la = cv2.imread(str(tmp_path / "a" / "gtFine" / "val" / "darmstadt" / f"{name}_gtFine_labelIds.png"))
    lb = cv2.imread(str(tmp_path / "b" / "gtFine" / "val" / "darmstadt" / f"{name}_gtFine_labelIds.png"))
    assert np.array_equal(la, lb)


@pytest.mark.parametrize("text", ["1024", "1024x1024", "10x5", "axb"])
def test_bad_size(text):
    with pytest.raises(ConfigError):
        parse_size(text)


def test_bad_synth_arguments(tmp_path):
    with pytest.raises(ConfigError, match="city"):
        synthesize(tmp_path, frames=1, city="bad_city", size=(256, 128))
    with pytest.raises(ConfigError, match="noise"):
        synthesize(tmp_path, frames=1, gps_noise_m=-1.0, size=(256, 128))
    assert parse_size("1024x512") == (1024, 512)


def test_error_schedule_syntax():
    assert parse_errors("fp,fn,none") == [ErrorSpec("fp", 8.0, 3.0), ErrorSpec("fn", 8.0, 3.0), ErrorSpec("none")]
    assert parse_errors(" none*2, fp:16x4.5*2 ,fn:12X3") == [
        ErrorSpec("none"),
        ErrorSpec("none"),
        ErrorSpec("fp", 16.0, 4.5),
        ErrorSpec("fp", 16.0, 4.5),
        ErrorSpec("fn", 12.0, 3.0),
    ]
    assert [str(e) for e in parse_errors("fp:16x4,none")] == ["fp:16x4", "none"]
    for bad in ("", "fx", "fp,", "none:3x2", "fp:0x1", "fp:12x40", "fp*0", "fp:12", "fp*2*2"):
        with pytest.raises(ConfigError, match="error schedule"):
            parse_errors(bad)


def test_synth_error_schedule_chooses_kind_and_patch_size_per_frame(tmp_path):
    frames = synthesize(tmp_path, frames=4, seed=0, size=(256, 128), errors="none,fp:14x4,fn:12x2.5")
    assert [f.scheduled_error for f in frames] == ["none", "fp:14x4", "fn:12x2.5", "none"]
    assert [f.errors[0]["kind"] if f.errors else "none" for f in frames] == ["none", "fp", "fn", "none"]
    for frame, (length, width) in ((frames[1], (14.0, 4.0)), (frames[2], (12.0, 2.5))):
        ring = np.array(frame.errors[0]["polygon_vehicle"])
        # The patch is length along the road (vehicle x) by width across it (vehicle y).
        assert np.ptp(ring[:, 0]) == pytest.approx(length) and np.ptp(ring[:, 1]) == pytest.approx(width)
        assert frame.errors[0]["polygon_area_m2"] == pytest.approx(length * width)
        assert 8.0 <= frame.errors[0]["area_m2"] <= length * width
    truth = read_truth(tmp_path)
    assert [truth[f.name]["scheduled_error"] for f in frames] == ["none", "fp:14x4", "fn:12x2.5", "none"]
    with pytest.raises(ConfigError, match="error schedule"):
        synthesize(tmp_path / "bad", frames=1, size=(256, 128), errors="fp:12")


def test_synth_default_schedule_is_fp_fn_none_of_8x3(tmp_path):
    frames = synthesize(tmp_path, frames=3, seed=0, size=(256, 128))
    assert [f.scheduled_error for f in frames] == ["fp:8x3", "fn:8x3", "none"]
    assert [f.errors[0]["polygon_area_m2"] if f.errors else None for f in frames] == [24.0, 24.0, None]


def test_default_calibration_is_the_real_aachen_file(cityscapes_dir):
    real = json.loads((cityscapes_dir / "camera" / "aachen_000001_000019_camera.json").read_text())
    assert real == EXAMPLE_CALIBRATION
