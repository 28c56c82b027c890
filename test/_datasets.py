"""A small Cityscapes-layout dataset of real PNG and JSON files, for the converter, reader and replay tests."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from mapval_ros.dataset import VehicleState, write_vehicle
from mapval_ros.validation.camera import EXAMPLE_CALIBRATION

#: The camera JSON of every frame (``make_dataset`` without ``camera``).
CAMERA = EXAMPLE_CALIBRATION
#: Compass headings of the three frames: north-bound, east-bound, south-west-bound.
HEADINGS = (0.0, 90.0, 225.0)
SIZE = (128, 64)  # the calibrated 2048×1024 divided by 16


def frame_files(root: Path, split: str, city: str, name: str) -> dict[str, Path]:
    """The four Cityscapes files of frame ``name``, by their layout folder."""
    return {
        folder: root / folder / split / city / f"{name}{suffix}"
        for folder, suffix in (
            ("leftImg8bit", "_leftImg8bit.png"),
            ("gtFine", "_gtFine_labelIds.png"),
            ("camera", "_camera.json"),
            ("vehicle", "_vehicle.json"),
        )
    }


def make_dataset(
    root: Path,
    city: str = "testcity",
    frames: int = 3,
    size: tuple[int, int] = SIZE,
    camera: dict | None = None,
    seed: int = 0,
) -> list[str]:
    """A Cityscapes-layout dataset of real PNG/JSON files; labelIds predictions in root/predictions."""
    rng = np.random.default_rng(seed)
    width, height = size
    names = []
    for i in range(frames):
        name = f"{city}_{i:06d}_000019"
        files = frame_files(root, "train", city, name)
        for path in files.values():
            path.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(files["leftImg8bit"]), rng.integers(0, 256, (height, width, 3), dtype=np.uint8))
        cv2.imwrite(str(files["gtFine"]), rng.integers(0, 34, (height, width), dtype=np.uint8))
        files["camera"].write_text(json.dumps(camera or CAMERA))
        write_vehicle(
            files["vehicle"],
            VehicleState(49.8721 + 1e-4 * i, 8.6512 - 1e-4 * i, HEADINGS[i % len(HEADINGS)], 4.5 + i, 0.01 * i, 11.0),
        )
        prediction = root / "predictions" / city / f"{name}_pred_labelIds.png"
        prediction.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(prediction), rng.integers(0, 34, (height, width), dtype=np.uint8))
        names.append(name)
    return names
