"""A corrupted frame is skipped with its reason by validate and localize, never turned into plausible numbers."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import pytest

from mapval_ros.cli import main
from mapval_ros.dataset import CityscapesDataset, check_frame, read_label_png, read_vehicle
from mapval_ros.errors import CalibrationError, DatasetError
from mapval_ros.synth.generate import synthesize
from mapval_ros.validation.camera import CameraModel


def _json_edit(path: Path, section: str | None, key: str, value) -> None:
    data = json.loads(path.read_text())
    (data[section] if section else data)[key] = value
    path.write_text(json.dumps(data))


def _files(root: Path, name: str) -> dict[str, Path]:
    city = name.split("_")[0]
    return {
        "image": root / "leftImg8bit" / "val" / city / f"{name}_leftImg8bit.png",
        "labels": root / "gtFine" / "val" / city / f"{name}_gtFine_labelIds.png",
        "camera": root / "camera" / "val" / city / f"{name}_camera.json",
        "vehicle": root / "vehicle" / "val" / city / f"{name}_vehicle.json",
    }


def _labels_1024_for_a_2048_image(f):
    image = cv2.imread(str(f["image"]))
    cv2.imwrite(str(f["image"]), cv2.resize(image, (2048, 1024)))


def _jpeg_labels(f):
    labels = cv2.imread(str(f["labels"]), cv2.IMREAD_UNCHANGED)
    ok, data = cv2.imencode(".jpg", labels, [cv2.IMWRITE_JPEG_QUALITY, 95])
    f["labels"].write_bytes(data.tobytes())


def _foreign_ids(f):
    labels = cv2.imread(str(f["labels"]), cv2.IMREAD_UNCHANGED)
    labels[:10, :10] = 200
    cv2.imwrite(str(f["labels"]), labels)


def _not_a_scale(f):
    labels = cv2.imread(str(f["labels"]), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(f["labels"]), cv2.resize(labels, (1000, 500), interpolation=cv2.INTER_NEAREST))
    image = cv2.imread(str(f["image"]))
    cv2.imwrite(str(f["image"]), cv2.resize(image, (1000, 500)))


def _far_away(f):
    data = json.loads(f["vehicle"].read_text())
    _json_edit(f["vehicle"], None, "gpsLatitude", data["gpsLatitude"] + 0.5)


#: Each corruption and the words its skip reason must contain.
CORRUPTIONS = {
    "labels_1024_for_a_2048_image": (_labels_1024_for_a_2048_image, "ground truth is 1024×512 but its camera image"),
    "fx_1e308": (lambda f: _json_edit(f["camera"], "intrinsic", "fx", 1e308), "field of view"),
    "heading_1e308": (lambda f: _json_edit(f["vehicle"], None, "gpsHeading", 1e308), "not a compass heading"),
    "heading_360": (lambda f: _json_edit(f["vehicle"], None, "gpsHeading", 360.0), "not a compass heading"),
    "position_0_0": (
        lambda f: (
            _json_edit(f["vehicle"], None, "gpsLatitude", 0.0),
            _json_edit(f["vehicle"], None, "gpsLongitude", 0.0),
        ),
        "0, 0",
    ),
    "jpeg_labels": (_jpeg_labels, "a JPEG file"),
    "foreign_label_ids": (_foreign_ids, "hold no labelIds label (e.g. 200)"),
    "labels_not_a_scale_of_the_calibration": (_not_a_scale, "not the calibrated 2048×1024"),
    "outside_the_map": (_far_away, "outside the map's roads"),
    "camera_below_ground": (lambda f: _json_edit(f["camera"], "extrinsic", "z", -1.2), "above the ground"),
    "speed_1e308": (lambda f: _json_edit(f["vehicle"], None, "speed", 1e308), "beyond any car"),
}


@pytest.fixture(scope="module")
def corrupted(tmp_path_factory):
    """A town of one clean frame and one corrupted frame per corruption, and the frame each went to."""
    root = tmp_path_factory.mktemp("corrupted")
    synthesize(root, frames=len(CORRUPTIONS) + 1, seed=4, size=(1024, 512))
    names = [f.name for f in CityscapesDataset(root).frames("val")]
    clean, targets = names[0], dict(zip(CORRUPTIONS, names[1:], strict=True))
    for kind, name in targets.items():
        CORRUPTIONS[kind][0](_files(root, name))
    return root, clean, targets


@pytest.mark.parametrize("command", ["validate", "localize"])
def test_every_corrupted_frame_is_skipped_with_its_reason(corrupted, tmp_path, capsys, command):
    root, clean, targets = corrupted
    out = tmp_path / "out.csv"
    code = main([command, "--dataset", str(root), "--split", "val", "--map", str(root / "town.osm"), "--out", str(out)])
    stdout, err = capsys.readouterr()
    assert code == 0
    with out.open(newline="") as f:
        assert [row["frame"] for row in csv.DictReader(f)] == [clean]
    for kind, name in targets.items():
        line = next((ln for ln in err.splitlines() if f"skipping {name}:" in ln), "")
        assert CORRUPTIONS[kind][1] in line, (kind, line)
    assert (
        f"skipped {len(targets)} of {len(targets) + 1}" in err
        if command == "validate"
        else f"{len(targets)} skipped" in stdout
    )


def test_a_prediction_at_half_the_calibrated_size_is_validated(corrupted, tmp_path, capsys):
    """A segmentation at a lower resolution than the calibration scales the intrinsics."""
    root, clean, _ = corrupted
    predictions = tmp_path / "predictions"
    predictions.mkdir()
    labels = cv2.imread(str(_files(root, clean)["labels"]), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(predictions / f"{clean}_pred.png"), cv2.resize(labels, (512, 256), interpolation=cv2.INTER_NEAREST))
    out = tmp_path / "pred.csv"
    assert (
        main(
            [
                "validate",
                "--dataset",
                str(root),
                "--split",
                "val",
                "--city",
                "darmstadt",
                "--map",
                str(root / "town.osm"),
                "--predictions",
                str(predictions),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    with out.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["frame"] for r in rows] == [clean] and float(rows[0]["dice"]) > 0.9


def test_check_frame_is_what_the_converter_calls(corrupted):
    root, clean, targets = corrupted
    frames = {f.name: f for f in CityscapesDataset(root).frames("val")}
    check = check_frame(frames[clean])
    assert check.camera.image_size == (2048, 1024) and check.vehicle is not None
    for kind in (
        "labels_1024_for_a_2048_image",
        "fx_1e308",
        "heading_1e308",
        "position_0_0",
        "jpeg_labels",
        "labels_not_a_scale_of_the_calibration",
        "camera_below_ground",
    ):
        with pytest.raises((DatasetError, CalibrationError), match=CORRUPTIONS[kind][1].split(" (")[0]):
            check_frame(frames[targets[kind]])
    # Decoded values are checked where they are decoded (the converter's workers read labels this way).
    with pytest.raises(DatasetError, match="hold no labelIds label"):
        read_label_png(frames[targets["foreign_label_ids"]].label_ids)


def test_real_calibrations_and_predictions_pass(cityscapes_dir):
    for path in sorted((cityscapes_dir / "camera").glob("*_camera.json")):
        horizontal, vertical = CameraModel.from_json(path).field_of_view_deg
        assert 40 < horizontal < 60 and 20 < vertical < 30
    for path in sorted((cityscapes_dir / "pidnet_predictions").glob("*.png")):
        assert read_label_png(path, "color").shape == (1024, 2048)
    for path in sorted((cityscapes_dir / "pseudo_gtFine").rglob("*_labelIds.png")):
        read_label_png(path, "labelIds")


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("gpsHeading", -0.5, "compass heading"),
        ("gpsHeading", float("nan"), "not finite"),
        ("yawRate", 1e6, "beyond any car"),
        ("outsideTemperature", 400.0, "outside -90..60"),
    ],
)
def test_vehicle_fields_have_bounds(tmp_path, field, value, words):
    path = tmp_path / "v.json"
    data = {
        "gpsHeading": 10.0,
        "gpsLatitude": 49.87,
        "gpsLongitude": 8.65,
        "outsideTemperature": 12.0,
        "speed": 8.0,
        "yawRate": 0.01,
    }
    path.write_text(json.dumps(dict(data, **{field: value})))
    with pytest.raises(DatasetError, match=words):
        read_vehicle(path)
    path.write_text(json.dumps(data))
    assert read_vehicle(path).heading_deg == 10.0
