"""The label table against cityscapesScripts, the decoders, and the label sets."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest

from mapval_ros.errors import ConfigError, DatasetError
from mapval_ros.validation import labels as L


def _reference(cityscapes_dir: Path):
    path = cityscapes_dir / "labels" / "labels.py"
    if not path.is_file():
        pytest.skip(f"no cityscapesScripts labels.py at {path}")
    spec = importlib.util.spec_from_file_location("cityscapes_reference_labels", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_table_matches_cityscapes_scripts(cityscapes_dir: Path) -> None:
    ref = _reference(cityscapes_dir)
    ours = [
        (
            lab.name,
            lab.id,
            lab.train_id,
            lab.category,
            lab.cat_id,
            lab.has_instances,
            lab.ignore_in_eval,
            tuple(lab.color),
        )
        for lab in L.LABELS
    ]
    theirs = [
        (
            lab.name,
            lab.id,
            lab.trainId,
            lab.category,
            lab.categoryId,
            lab.hasInstances,
            lab.ignoreInEval,
            tuple(lab.color),
        )
        for lab in ref.labels
    ]
    assert ours == theirs


def test_label_sets() -> None:
    assert np.flatnonzero(L.ROAD_LABELS).tolist() == [7]
    assert np.flatnonzero(L.FLAT_GROUND).tolist() == [6, 7, 8, 9, 10, 22]
    assert np.flatnonzero(L.NEVER_GROUND).tolist() == [0, 1, 2, 3, 255]
    assert np.flatnonzero(L.PAPER_OCCLUDERS).tolist() == [21, 24, 25, 26, 27, 28, 29, 30, 31, 32, 33, 255]
    ground = set(np.flatnonzero(L.GROUND_OCCLUDERS).tolist())
    assert ground == {4, 5} | set(range(11, 22)) | set(range(23, 34))
    # Each cell is exactly one of: outside the evaluation, flat ground, or occluder (ground set).
    valid = [lab.id & 0xFF for lab in L.LABELS]
    assert np.all((L.NEVER_GROUND.astype(int) + L.FLAT_GROUND + L.GROUND_OCCLUDERS)[valid] == 1)
    assert not np.any(L.ROAD_LABELS & (L.PAPER_OCCLUDERS | L.GROUND_OCCLUDERS))
    assert L.occluder_table("paper") is L.PAPER_OCCLUDERS
    with pytest.raises(ConfigError):
        L.occluder_table("trees")


def test_decode_label_ids_and_train_ids() -> None:
    ids = np.array([[0, 7, 26, 33], [255, 34, 200, 6]], dtype=np.uint8)
    assert L.decode_labels(ids, "labelIds").tolist() == [[0, 7, 26, 33], [255, 0, 0, 6]]
    train = np.array([[0, 1, 13, 18], [255, 19, 10, 8]], dtype=np.uint8)
    assert L.decode_labels(train, "trainIds").tolist() == [[7, 8, 26, 33], [0, 0, 23, 21]]
    # 34 and 200 are no labelId and 19 no trainId: counted (255, ignore, is a trainId value: not counted)
    assert L.decode_labels_counted(ids, "labelIds")[1] == 2
    assert L.decode_labels_counted(train, "trainIds")[1] == 1
    clean = np.array([[0, 7], [33, 255]], dtype=np.uint8)
    assert L.decode_labels_counted(clean, "labelIds")[1] == 0
    ids_only = np.array([[0, 7], [33, 26]], dtype=np.uint8)  # no license plate: read as it is, not copied
    labels, unknown = L.decode_labels_counted(ids_only, "labelIds")
    assert labels is ids_only and unknown == 0
    assert L.invalid_label_pixels(ids_only, "labelIds") == (0, None)
    assert L.invalid_label_pixels(ids, "labelIds") == (2, 34)
    with pytest.raises(DatasetError):
        L.decode_labels(ids.astype(np.uint16), "labelIds")
    with pytest.raises(ConfigError):
        L.decode_labels(ids, "instanceIds")


def test_decode_colour_both_palettes_and_unknown() -> None:
    colours = np.array(
        [
            [[128, 64, 128], [0, 0, 142], [153, 153, 153], [81, 0, 81]],
            [[250, 170, 160], [1, 2, 3], [0, 0, 0], [119, 11, 32]],
        ],
        dtype=np.uint8,
    )
    expected = [[7, 26, 17, 6], [9, 0, 0, 33]]
    assert L.decode_labels(colours, "color").tolist() == expected
    assert L.decode_labels(np.ascontiguousarray(colours[..., ::-1]), "color_bgr").tolist() == expected
    assert L.decode_labels_counted(colours, "color")[1] == 1  # (1, 2, 3) is in no palette
    # Every label's own colour decodes to a label of that colour; the 19-class palette is a subset.
    for lab in L.LABELS:
        decoded = int(L.decode_labels(np.array([[lab.color]], dtype=np.uint8), "color")[0, 0])
        assert tuple(L.PALETTE[decoded]) == lab.color
        if 0 <= lab.train_id < 255:
            assert decoded == lab.id
    with pytest.raises(DatasetError):
        L.decode_labels(colours[..., 0], "color")


def test_colorize_round_trips_label_ids() -> None:
    ids = np.arange(34, dtype=np.uint8).reshape(2, 17)
    back = L.decode_labels(L.colorize(ids), "color")
    assert np.all(L.PALETTE[back] == L.PALETTE[ids])


@pytest.mark.parametrize("name", ["frankfurt_000000_002196", "frankfurt_000000_003025"])
def test_pidnet_predictions_decode(cityscapes_dir: Path, name: str) -> None:
    path = cityscapes_dir / "pidnet_predictions" / f"{name}_leftImg8bit.png"
    if not path.is_file():
        pytest.skip(f"no prediction at {path}")
    rgb = cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    ids = L.decode_labels(rgb, "color")
    assert ids.shape == (1024, 2048) and ids.dtype == np.uint8
    assert np.count_nonzero(ids) / ids.size >= 0.999
    # A 19-class network only produces trained classes.
    trained = {lab.id for lab in L.LABELS if 0 <= lab.train_id < 255}
    assert set(np.unique(ids).tolist()) - {0} <= trained
    assert np.count_nonzero(ids == L.ROAD) / ids.size > 0.2
