"""Camera model: real Cityscapes calibrations, projection/ground-ray round trips, bad calibrations."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mapval_ros.errors import CalibrationError
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION, CameraModel, rotation


def _cameras(cityscapes_dir: Path) -> list[Path]:
    paths = sorted((cityscapes_dir / "camera").glob("*_camera.json"))
    if len(paths) != 4:
        pytest.skip("the four real camera JSONs are not present")
    return paths


def test_real_calibrations_give_the_horizon_their_pitch_implies(cityscapes_dir: Path) -> None:
    for path in _cameras(cityscapes_dir):
        raw = json.loads(path.read_text())
        cam = CameraModel.from_json(path)
        pitch, fy, v0 = raw["extrinsic"]["pitch"], raw["intrinsic"]["fy"], raw["intrinsic"]["v0"]
        assert raw["extrinsic"]["roll"] == 0.0 and abs(raw["extrinsic"]["yaw"]) < 0.03
        # Roll 0: rows where the ray is level satisfy −sin(p) − cos(p)(v − v0)/fy = 0, so
        # v_h = v0 − fy·tan(p): aachen 513.137 − 2265.30·tan(0.038) = 427.0; hamburg
        # 519.277 − 2225.54·tan(0.05) = 407.9. Yaw turns the camera about z and leaves it.
        expected = v0 - fy * math.tan(pitch)
        assert cam.horizon_row(cam.u0) == pytest.approx(expected, abs=1e-6)
        assert cam.horizon_row(0.0) == pytest.approx(expected, abs=1e-6)
        if path.name.startswith("aachen"):
            assert expected == pytest.approx(427.0, abs=0.1)
        if path.name.startswith("hamburg"):
            assert expected == pytest.approx(407.9, abs=0.1)
        # A point far ahead on the ground projects just below that row.
        u, v, valid = cam.project(np.array([[1000.0, 0.0, 0.0]]))
        assert valid[0] and expected < v[0] < expected + 3.0


def test_rotation_convention() -> None:
    # Positive pitch tilts the optical axis (camera x) down; positive yaw turns it left.
    assert rotation(0.0, 0.1, 0.0) @ np.array([1.0, 0.0, 0.0]) == pytest.approx([math.cos(0.1), 0, -math.sin(0.1)])
    assert rotation(0.1, 0.0, 0.0) @ np.array([1.0, 0.0, 0.0]) == pytest.approx([math.cos(0.1), math.sin(0.1), 0])
    r = rotation(0.3, -0.2, 0.1)
    assert r @ r.T == pytest.approx(np.eye(3))


def test_projection_hand_worked() -> None:
    # Level camera 1.5 m up at the origin, fx = fy = 1000, principal point (500, 250).
    cam = CameraModel(fx=1000, fy=1000, u0=500, v0=250, x=0, y=0, z=1.5, yaw=0, pitch=0, roll=0, width=1000, height=500)
    # 10 m ahead, 2 m left, on the ground: u = 500 − 1000·2/10 = 300, v = 250 + 1000·1.5/10 = 400.
    u, v, valid = cam.project(np.array([[10.0, 2.0, 0.0], [-5.0, 0.0, 0.0], [10.0, 20.0, 0.0]]))
    assert (u[0], v[0]) == pytest.approx((300.0, 400.0))
    assert valid.tolist() == [True, False, False]
    x, y, ok = cam.ground_points(np.array([300.0, 500.0]), np.array([400.0, 100.0]))
    assert ok.tolist() == [True, False]
    assert (x[0], y[0]) == pytest.approx((10.0, 2.0))


def test_ground_points_round_trip_real_camera() -> None:
    cam = CameraModel.from_json(EXAMPLE_CALIBRATION)
    rng = np.random.default_rng(3)
    u = rng.uniform(0, 2047, 500)
    v = rng.uniform(440, 1023, 500)
    x, y, ok = cam.ground_points(u, v)
    assert ok.all() and (x > cam.x).all()
    u2, v2, valid = cam.project(np.stack([x, y, np.zeros_like(x)], axis=1))
    assert valid.all()
    assert np.abs(u2 - u).max() < 1e-6 and np.abs(v2 - v).max() < 1e-6
    assert not cam.ground_points(np.array([1000.0]), np.array([300.0]))[2][0]


def test_scaled_intrinsics_match_a_resized_image() -> None:
    cam = CameraModel.from_json(EXAMPLE_CALIBRATION)
    small = cam.scaled(256, 128)
    assert small.image_size == (256, 128) and small.fx == pytest.approx(2262.52 / 8)
    pts = np.array([[8.0, 1.0, 0.0], [25.0, -4.0, 0.0], [15.0, 3.0, 1.0]])
    u, v, _ = cam.project(pts)
    us, vs, _ = small.project(pts)
    # Same point, pixel centres aligned as cv2.resize aligns them: u' = (u + 0.5)/8 − 0.5.
    assert us == pytest.approx((u + 0.5) / 8 - 0.5) and vs == pytest.approx((v + 0.5) / 8 - 0.5)


def test_json_round_trip(tmp_path: Path) -> None:
    cam = CameraModel.from_json(EXAMPLE_CALIBRATION)
    path = tmp_path / "x_camera.json"
    path.write_text(json.dumps(cam.to_json_dict()))
    again = CameraModel.from_json(path)
    assert again == cam
    assert cam.to_json_dict() == EXAMPLE_CALIBRATION


def _broken(section: str, field: str, value) -> dict:
    data = json.loads(json.dumps(EXAMPLE_CALIBRATION))
    if value is None:
        del data[section][field]
    else:
        data[section][field] = value
    return data


@pytest.mark.parametrize(
    ("section", "field", "value", "message"),
    [
        ("intrinsic", "fx", None, "missing"),
        ("extrinsic", "pitch", None, "missing"),
        ("intrinsic", "fy", float("nan"), "non-finite"),
        ("extrinsic", "z", float("inf"), "non-finite"),
        ("intrinsic", "fx", -2262.0, "focal"),
        ("intrinsic", "fy", 0.0, "focal"),
        ("extrinsic", "z", -1.2, "above the ground"),
        ("intrinsic", "u0", 5000.0, "principal point"),
        ("extrinsic", "pitch", -1.2, "looks away"),
        ("extrinsic", "roll", math.pi, "looks away"),
        ("intrinsic", "v0", "abc", "not a number"),
    ],
)
def test_bad_calibrations_raise(section: str, field: str, value, message: str) -> None:
    with pytest.raises(CalibrationError, match=message):
        CameraModel.from_json(_broken(section, field, value))


def test_unreadable_file_raises(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(CalibrationError, match="cannot read"):
        CameraModel.from_json(path)
    with pytest.raises(CalibrationError, match="cannot read"):
        CameraModel.from_json(tmp_path / "absent.json")
