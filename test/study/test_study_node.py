"""``thresholds.yaml`` from a study is a parameters file the validator node loads, and it changes the node's alarms."""

from __future__ import annotations

import csv
from pathlib import Path

import yaml
from diagnostic_msgs.msg import DiagnosticStatus

from _node_probe import VALIDATION, Stamps, node_and_probe, status_of, values
from _study import Generated
from mapval_ros.dataset import read_label_png
from mapval_ros.geo import GeoPose

_stamp = Stamps()


def test_the_node_takes_the_studys_thresholds_and_alarms_by_them(
    clean: Generated, clean_report: Path, tmp_path: Path
) -> None:
    thresholds = clean_report / "thresholds.yaml"
    alarms = yaml.safe_load(thresholds.read_text())["mapval_validator"]["ros__parameters"]["alarms"]
    with (clean_report / "frames.csv").open(newline="") as f:
        fp_frame = next(r["frame"] for r in csv.DictReader(f) if r["kept"] == "1" and r["reported"] == "fp")
    truth = clean.truth[fp_frame]
    labels = read_label_png(clean.root / truth["prediction"])
    pose = GeoPose.from_compass(truth["true_lat"], truth["true_lon"], truth["true_heading_deg"])
    with node_and_probe(clean.map_file, log=tmp_path / "node.log", name="probe_study", params_file=thresholds) as probe:
        names = [f"alarms.{k}" for k in alarms]
        answer = probe.parameter_answer(lambda c: c.get_parameters(names), "the node's alarm parameters")
        loaded = {n: v.double_value for n, v in zip(names, answer.values, strict=True)}
        assert loaded == {f"alarms.{k}": float(v) for k, v in alarms.items()}

        _, array = probe.send_until_validated(_stamp, labels, pose)
        for _ in range(2):  # raise_k = 3 bad frames of the last 5
            array = probe.send_frame(_stamp(), labels, pose)
    status = status_of(array, VALIDATION)
    ios = float(values(status)["ios"])
    # The default thresholds (IoS warn 0.85, error 0.70) make this frame a WARN at most; the study's an ERROR.
    assert ios >= 0.70 and ios < alarms["ios_error"]
    assert status.level == DiagnosticStatus.ERROR, status.message
    assert "false-positive road: IoS" in status.message
