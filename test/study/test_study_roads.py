"""The study's roads most often missed and invented: sums by hand, and a study whose network misses a side street."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import pytest

from _side_street import street_frame
from _study import Generated
from mapval_ros.cli import main
from mapval_ros.dataset import VehicleState, write_vehicle
from mapval_ros.geo import yaw_to_compass
from mapval_ros.map import open_map
from mapval_ros.study.record import FrameRecord
from mapval_ros.study.roads import CSV_COLUMNS, most_often, off_map, roads_markdown, roads_summary
from mapval_ros.synth.generate import synthesize
from mapval_ros.synth.town import TOWN_LAT, TOWN_LON
from mapval_ros.synth.truth import read_truth

#: How many frames the network misses the side street in.
MISSED = 3


def _road(way, name, highway, fp, fn) -> dict:
    return {"way_id": way, "name": name, "highway": highway, "fp_m2": fp, "fn_m2": fn}


def _record(frame: str, roads: list[dict]) -> FrameRecord:
    return FrameRecord(frame, "val", "town", "no", roads=roads)


RECORDS = [
    _record("a", [_road(7, "Lindenweg", "residential", 0.0, 12.0), _road(None, "", "", 3.0, 0.0)]),
    _record("b", [_road(7, "", "residential", 2.5, 0.5), _road(9, "", "service", 0.0, 4.0)]),
    _record("c", [_road(9, "", "service", 0.0, 2.0), _road(7, "Lindenweg", "residential", 0.0, 1.5)]),
    _record("d", [_road(9, "", "service", 0.2, 6.0), _road(None, "", "", 0.8, 0.0)]),
    _record("e", []),
]


def test_the_same_way_adds_up_over_frames_and_frames_count_above_the_floor() -> None:
    missed = most_often(RECORDS, "fn")
    # By hand: way 9 has FN above 1 m² in b, c, d (3 frames, 12 m²); way 7 in a, c (0.5 m² in b is below: 2, 14 m²).
    assert [(r.way_id, r.frames, r.area_m2) for r in missed] == [(9, 3, 12.0), (7, 2, 14.0)]
    assert [r.label for r in missed] == ["way 9", "Lindenweg (way 7)"]  # a name seen in any frame; else the id
    invented = most_often(RECORDS, "fp")  # way 7 in b only (2.5 m²); way 9's 0.2 m² never passes the floor
    assert [(r.way_id, r.name, r.frames, r.area_m2) for r in invented] == [(7, "Lindenweg", 1, 2.5)]
    assert off_map(RECORDS) == {"frames": 1, "fp_m2": 3.8}
    assert most_often(RECORDS, "fn", top=1)[0].way_id == 9


def test_the_report_section_shows_the_id_for_a_road_without_a_name() -> None:
    text = "\n".join(roads_markdown(roads_summary(RECORDS)))
    assert "| way 9 | 9 | service | 3 | 12.0 |" in text
    assert "| Lindenweg (way 7) | 7 | residential | 2 | 14.0 |" in text
    assert "False positives off the map: 3.8 m², above 1 m² in 1 frames." in text
    empty = "\n".join(roads_markdown(roads_summary([_record("x", [])])))
    assert empty.count("| none above 1 m² |") == 2


def _add_street_frames(root: Path, street: str, count: int) -> tuple[set[str], int, float]:
    """``count`` frames on ``street`` of the generated town whose prediction misses road on the lane ahead, written
    beside the generated ones: their names, the street's way id and the missed area."""
    tile = open_map(root / "town.osm").tile(TOWN_LAT, TOWN_LON, 400.0)
    city = next(iter(read_truth(root).values()))["city"]
    names, area = set(), 0.0
    for i in range(count):
        f = street_frame(tile, street, "fn", size=(512, 256), along_m=4.0 + 6.0 * i)
        name = f"{city}_{900 + i:06d}_000019"
        sub = Path("val") / city
        for path, image in (
            (root / "leftImg8bit" / sub / f"{name}_leftImg8bit.png", cv2.cvtColor(f.rgb, cv2.COLOR_RGB2BGR)),
            (root / "gtFine" / sub / f"{name}_gtFine_labelIds.png", f.truth),
            (root / "predictions" / city / f"{name}_pred_labelIds.png", f.labels),
        ):
            assert cv2.imwrite(str(path), image)
        camera = next((root / "camera" / sub).glob("*_camera.json"))  # the generated frames' calibration
        (root / "camera" / sub / f"{name}_camera.json").write_text(camera.read_text())
        heading = float(yaw_to_compass(f.pose.yaw))
        write_vehicle(
            root / "vehicle" / sub / f"{name}_vehicle.json",
            VehicleState(f.pose.lat, f.pose.lon, heading, 5.0, 0.0, 15.0),
        )
        names.add(name)
        area += f.error.area_m2
    return names, f.way_id, area


@pytest.fixture(scope="module")
def side_street(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, set[str], int, float]:
    root = tmp_path_factory.mktemp("side_street")
    synthesize(root, frames=4, seed=2, size=(512, 256), errors="none")
    names, way, area = _add_street_frames(root, "Sackgasse", MISSED)
    out = root / "report"
    generated = Generated(root, root / "town.osm", {})
    # The paper's metrics (no map-edge tolerance): the missed street's whole area counts, as the generator has it.
    assert main(generated.study_args(out, "--examples", "0", "--edge-tolerance", "0")) == 0
    return root, out, names, way, area


def test_a_side_street_the_network_misses_in_several_frames_leads_the_report(side_street) -> None:
    root, out, names, way, area = side_street
    roads = json.loads((out / "summary.json").read_text())["roads"]
    top = roads["most_missed"][0]
    assert (top["way_id"], top["name"], top["highway"], top["frames"]) == (way, "Sackgasse", "residential", MISSED)
    assert top["area_m2"] == pytest.approx(area, rel=0.15)
    assert all(r["frames"] < MISSED for r in roads["most_missed"][1:])
    text = (out / "report.md").read_text()
    assert f"| Sackgasse (way {way}) | {way} | residential | {MISSED} |" in text
    with (out / "roads.csv").open(newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == CSV_COLUMNS
        rows = list(reader)
    for name in names:  # each of those frames: its most missed road is the side street
        mine = [r for r in rows if r["frame"] == name]
        assert max(mine, key=lambda r: float(r["fn_m2"]))["way_id"] == str(way)


def test_a_resumed_study_keeps_each_frames_roads_and_one_of_an_earlier_mapval_must_be_run_again(
    side_street, capsys
) -> None:
    root, out, _, _, _ = side_street
    generated = Generated(root, root / "town.osm", {})
    before = (out / "roads.csv").read_text(), json.loads((out / "summary.json").read_text())["roads"]
    assert main(generated.study_args(out, "--resume", "--examples", "0", "--edge-tolerance", "0")) == 0
    assert ((out / "roads.csv").read_text(), json.loads((out / "summary.json").read_text())["roads"]) == before
    lines = (out / "frames.jsonl").read_text().splitlines()
    header = json.loads(lines[0])
    old = out.parent / "old"
    old.mkdir()
    earlier = [{**json.loads(line), "roads": None} for line in lines[1:]]
    for record in earlier:
        del record["roads"]
    (old / "frames.jsonl").write_text(
        "\n".join(json.dumps(r) for r in [{**header, "format": "mapval study frames 1"}, *earlier]) + "\n"
    )
    capsys.readouterr()
    assert main(generated.study_args(old, "--resume", "--examples", "0", "--edge-tolerance", "0")) == 2
    assert "earlier mapval, without the roads" in capsys.readouterr().err
    # Format 2 records have their roads but do not say whether each frame is judged: resuming one is refused too.
    unjudged = [{k: v for k, v in json.loads(line).items() if k != "not_judged"} for line in lines[1:]]
    (old / "frames.jsonl").write_text(
        "\n".join(json.dumps(r) for r in [{**header, "format": "mapval study frames 2"}, *unjudged]) + "\n"
    )
    assert main(generated.study_args(old, "--resume", "--examples", "0", "--edge-tolerance", "0")) == 2
    assert "earlier mapval, without whether each frame is judged" in capsys.readouterr().err
