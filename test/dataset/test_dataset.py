"""The Cityscapes reader on a generated tree and on the real material in ../shared/data/cityscapes."""

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from mapval_ros.dataset import (
    CityscapesDataset,
    FrameRef,
    VehicleState,
    find_predictions,
    parse_name,
    read_image,
    read_label_png,
    read_vehicle,
    write_vehicle,
)
from mapval_ros.errors import DatasetError
from mapval_ros.validation.labels import EGO_VEHICLE, LABELS, NAME_TO_ID, PALETTE, ROAD, UNLABELED

VEHICLE = {
    "gpsHeading": 90.0,
    "gpsLatitude": 49.8728,
    "gpsLongitude": 8.6512,
    "outsideTemperature": 12.5,
    "speed": 8.3,
    "yawRate": -0.01,
}


def _touch_frame(
    root: Path, split: str, city: str, seq: str, frame: str, parts=("image", "label", "camera", "vehicle")
):
    name = f"{city}_{seq}_{frame}"
    files = {
        "image": root / "leftImg8bit" / split / city / f"{name}_leftImg8bit.png",
        "label": root / "gtFine" / split / city / f"{name}_gtFine_labelIds.png",
        "camera": root / "camera" / split / city / f"{name}_camera.json",
        "vehicle": root / "vehicle" / split / city / f"{name}_vehicle.json",
    }
    for key in parts:
        path = files[key]
        path.parent.mkdir(parents=True, exist_ok=True)
        if key == "vehicle":
            path.write_text(json.dumps(VEHICLE))
        elif key == "camera":
            path.write_text("{}")
        else:
            cv2.imwrite(str(path), np.full((4, 8), NAME_TO_ID["road"], np.uint8))
    return files


def test_frames_sorted_with_missing_files_as_none(tmp_path):
    _touch_frame(tmp_path, "val", "darmstadt", "000002", "000019")
    _touch_frame(tmp_path, "val", "darmstadt", "000001", "000019", parts=("camera", "vehicle"))
    _touch_frame(tmp_path, "val", "bremen", "000000", "000019", parts=("image",))
    _touch_frame(tmp_path, "train", "aachen", "000000", "000019")
    # Other gtFine products and stray files are not frames of their own.
    extra = tmp_path / "gtFine" / "val" / "darmstadt" / "darmstadt_000002_000019_gtFine_color.png"
    cv2.imwrite(str(extra), np.zeros((4, 8, 3), np.uint8))
    (tmp_path / "camera" / "val" / "darmstadt" / "notes.txt").write_text("x")
    ds = CityscapesDataset(tmp_path)
    assert ds.splits() == ["train", "val"]
    assert ds.cities("val") == ["bremen", "darmstadt"]
    frames = ds.frames("val")
    assert [f.name for f in frames] == ["bremen_000000_000019", "darmstadt_000001_000019", "darmstadt_000002_000019"]
    bremen, d1, d2 = frames
    assert bremen.image is not None and bremen.label_ids is None and bremen.camera is None and bremen.vehicle is None
    assert d1.image is None and d1.label_ids is None and d1.camera.name == "darmstadt_000001_000019_camera.json"
    assert d2.label_ids.name == "darmstadt_000002_000019_gtFine_labelIds.png"
    assert (d2.split, d2.city, d2.seq, d2.frame) == ("val", "darmstadt", "000002", "000019")
    assert [f.name for f in ds.frames("val", cities=["darmstadt"])] == [d1.name, d2.name]
    assert [f.split for f in ds.frames("all")] == ["train", "val", "val", "val"]
    assert ds.cities("all") == ["aachen", "bremen", "darmstadt"]
    with pytest.raises(AttributeError):
        d2.city = "x"  # frozen


def test_unknown_split_city_or_root_is_a_clear_error(tmp_path):
    _touch_frame(tmp_path, "val", "darmstadt", "000000", "000019")
    ds = CityscapesDataset(tmp_path)
    with pytest.raises(DatasetError, match="split 'test' not in"):
        ds.frames("test")
    with pytest.raises(DatasetError, match="city hamburg not in split 'val'"):
        ds.frames("val", cities=["hamburg"])
    with pytest.raises(DatasetError, match="not a directory"):
        CityscapesDataset(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="none of the Cityscapes folders"):
        CityscapesDataset(tmp_path / "empty")


def test_parse_name():
    assert parse_name("frankfurt_000000_002196_leftImg8bit.png") == ("frankfurt", "000000", "002196")
    assert parse_name("monchengladbach_000000_026602_gtFine_labelIds.png") == ("monchengladbach", "000000", "026602")
    assert parse_name("leftImg8bit.png") is None
    assert parse_name("aachen_1_19.png") is None


def test_vehicle_round_trip_and_pose(tmp_path):
    state = VehicleState(
        lat=50.7809371,
        lon=6.0833728,
        heading_deg=124.19873,
        speed=3.2497637,
        yaw_rate=0.2014096,
        outside_temperature=19.5,
    )
    path = tmp_path / "vehicle" / "aachen_000000_000019_vehicle.json"
    write_vehicle(path, state)
    data = json.loads(path.read_text())
    assert list(data) == ["gpsHeading", "gpsLatitude", "gpsLongitude", "outsideTemperature", "speed", "yawRate"]
    assert data["gpsHeading"] == 124.19873
    assert read_vehicle(path) == state
    # Compass 90 deg (east) is ENU yaw 0; compass 0 (north) is yaw +pi/2.
    east = VehicleState(50.0, 6.0, 90.0, 0.0, 0.0, 0.0).pose
    assert east.yaw == pytest.approx(0.0) and east.lat == 50.0 and east.lon == 6.0
    assert VehicleState(50.0, 6.0, 0.0, 0.0, 0.0, 0.0).pose.yaw == pytest.approx(math.pi / 2)


@pytest.mark.parametrize(
    "content, message",
    [
        ("{", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        (json.dumps({k: v for k, v in VEHICLE.items() if k != "gpsHeading"}), "no 'gpsHeading'"),
        (json.dumps({**VEHICLE, "gpsLatitude": "north"}), "gpsLatitude is not a number"),
        (json.dumps({**VEHICLE, "gpsLatitude": float("nan")}), "not finite"),
        (json.dumps({**VEHICLE, "gpsLatitude": 123.0}), "out of range"),
    ],
)
def test_bad_vehicle_json_names_the_file(tmp_path, content, message):
    path = tmp_path / "x_vehicle.json"
    path.write_text(content)
    with pytest.raises(DatasetError, match=message) as info:
        read_vehicle(path)
    assert "x_vehicle.json" in str(info.value)
    with pytest.raises(DatasetError, match="cannot read .*missing_vehicle.json"):
        read_vehicle(tmp_path / "missing_vehicle.json")


def test_label_png_encodings_and_bad_files(tmp_path):
    ids = np.array(
        [
            [NAME_TO_ID[n] for n in ("road", "sidewalk", "car", "sky")],
            [NAME_TO_ID[n] for n in ("ego vehicle", "unlabeled", "building", "terrain")],
        ],
        np.uint8,
    )
    cv2.imwrite(str(tmp_path / "ids.png"), ids)
    assert np.array_equal(read_label_png(tmp_path / "ids.png", "labelIds"), ids)
    # Colour PNG in the RGB palette; cv2 wants BGR to write it.
    cv2.imwrite(str(tmp_path / "color.png"), cv2.cvtColor(PALETTE[ids], cv2.COLOR_RGB2BGR))
    decoded = read_label_png(tmp_path / "color.png", "color")
    # Black ids (ego vehicle, unlabeled) all decode to unlabeled; the rest exactly.
    assert np.array_equal(decoded, np.where(ids == EGO_VEHICLE, UNLABELED, ids))
    train = np.array([[0, 1, 13, 10], [255, 255, 2, 9]], np.uint8)
    cv2.imwrite(str(tmp_path / "train.png"), train)
    assert np.array_equal(
        read_label_png(tmp_path / "train.png", "trainIds"), np.where(ids == EGO_VEHICLE, UNLABELED, ids)
    )
    (tmp_path / "corrupt.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    with pytest.raises(DatasetError, match="cannot decode image .*corrupt.png"):
        read_label_png(tmp_path / "corrupt.png")
    with pytest.raises(DatasetError, match="missing file .*absent.png"):
        read_label_png(tmp_path / "absent.png")
    with pytest.raises(DatasetError, match="one channel"):
        read_label_png(tmp_path / "color.png", "labelIds")
    cv2.imwrite(str(tmp_path / "deep.png"), ids.astype(np.uint16) * 1000)
    with pytest.raises(DatasetError, match="8-bit"):
        read_label_png(tmp_path / "deep.png")
    with pytest.raises(DatasetError, match="encoding"):
        read_label_png(tmp_path / "ids.png", "rgb")


def test_find_predictions_nested_and_duplicates(tmp_path):
    for rel in ("val/darmstadt/darmstadt_000000_000019_pred.png", "darmstadt_000001_000019.png", "readme.png"):
        path = tmp_path / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), np.zeros((2, 2), np.uint8))
    found = find_predictions(tmp_path)
    assert sorted(found) == ["darmstadt_000000_000019", "darmstadt_000001_000019"]
    assert found["darmstadt_000000_000019"].name == "darmstadt_000000_000019_pred.png"
    cv2.imwrite(str(tmp_path / "darmstadt_000000_000019_color.png"), np.zeros((2, 2), np.uint8))
    with pytest.raises(DatasetError, match="two predictions for frame darmstadt_000000_000019"):
        find_predictions(tmp_path)
    with pytest.raises(DatasetError, match="not a directory"):
        find_predictions(tmp_path / "absent")


def test_real_pseudo_gtfine_tree(cityscapes_dir):
    ds = CityscapesDataset(cityscapes_dir / "pseudo_gtFine")
    assert ds.splits() == ["val"] and ds.cities("val") == ["frankfurt"]
    (frame,) = ds.frames("val")
    assert isinstance(frame, FrameRef) and frame.name == "frankfurt_000000_000294"
    assert frame.camera is None and frame.vehicle is None and frame.image is not None
    labels = read_label_png(frame.label_ids)
    assert labels.shape == (128, 256)
    # The real labelIds hold road, sidewalk, car, sky and the ego vehicle among others.
    assert {NAME_TO_ID[n] for n in ("ego vehicle", "road", "sidewalk", "sky", "car")} <= set(np.unique(labels).tolist())
    train = read_label_png(frame.label_ids.with_name("frankfurt_000000_000294_gtFine_labelTrainIds.png"), "trainIds")
    trained = np.isin(labels, [label.id for label in LABELS if 0 <= label.train_id < 255])
    assert np.mean(train[trained] == labels[trained]) > 0.99
    assert read_image(frame.image).shape == (128, 256, 3)


def test_real_pidnet_predictions_found_and_decoded(cityscapes_dir):
    found = find_predictions(cityscapes_dir / "pidnet_predictions")
    assert sorted(found) == ["frankfurt_000000_002196", "frankfurt_000000_003025"]
    for path in found.values():
        labels = read_label_png(path, "color")
        assert labels.shape == (1024, 2048)
        assert np.mean(labels != 0) >= 0.999
        # Road fills a large part of the lower half of a driving scene.
        assert np.mean(labels[600:] == ROAD) > 0.2
