"""The validate CSVs' rows: each column's text comes from its typed field, in the header's order."""

from __future__ import annotations

import math

from mapval_ros.cli.validate_rows import ATTRIBUTION_COLUMNS, COLUMNS, MetricsRow, RoadRow, cells
from mapval_ros.geo import GeoPose
from mapval_ros.validation.attribution import RoadError
from mapval_ros.validation.metrics import Metrics


def test_a_metrics_row_is_written_with_each_columns_decimals_and_nan_for_an_undefined_metric():
    metrics = Metrics(math.nan, 0.5, 2 / 3, 10, 0, 20, 30, 4, 50, 0.25, "no road in view")
    row = MetricsRow.of("f_000000_000019", "val", "f", GeoPose.from_compass(49.5, 8.25, 90.0), metrics)
    text = dict(zip(COLUMNS, cells(row), strict=True))
    assert text["frame"] == "f_000000_000019" and text["split"] == "val" and text["city"] == "f"
    assert (text["lat"], text["lon"], text["heading_deg"]) == ("49.50000000", "8.25000000", "90.0000")
    assert (text["ios"], text["iom"], text["dice"]) == ("nan", "0.500000", "0.666667")
    assert (text["tp_area_m2"], text["fn_area_m2"], text["map_area_m2"]) == ("2.500", "5.000", "7.500")
    assert text["occluded_map_area_m2"] == "1.000" and text["note"] == "no road in view"
    assert row.dice == 2 / 3  # the number itself, not its text


def test_a_road_row_off_the_map_has_no_way_id_and_is_named_off_map():
    off_map = RoadRow.of("f", RoadError(None, "", "", 3.25, 0.0))
    on_road = RoadRow.of("f", RoadError(4312, "Wilhelminenstraße", "residential", 0.0, 1.5))
    assert ATTRIBUTION_COLUMNS == ("frame", "way_id", "name", "highway", "fp_m2", "fn_m2")
    assert cells(off_map) == ["f", "", "off-map", "", "3.250", "0.000"]
    assert cells(on_road) == ["f", "4312", "Wilhelminenstraße", "residential", "0.000", "1.500"]
