"""config/diagnostic_aggregator.yaml groups every status the running node publishes under /Validation.

diagnostic_aggregator is not installable here, so :class:`GenericAnalyzer` below does what its
GenericAnalyzer does with a status name (ros/diagnostics, generic_analyzer.cpp and status_item.hpp):
``match`` tries ``regex`` (whole name), ``expected`` and ``name`` (equal), ``startswith``, ``contains``;
the reported name is ``<base path>/<path>/<name with "/" as " ">`` with each ``remove_prefix``
removed from the start of its last part, then a leading ":" and spaces; ``find_and_remove_prefix``
is ``startswith`` and ``remove_prefix`` at once. The matching parameters are read as string arrays.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import pytest
import yaml

from _node_probe import ANSWER_TIMEOUT_S, INPUTS, VALIDATION, node_and_probe
from mapval_ros.resources import config_path

MATCH_KEYS = ("regex", "expected", "name", "startswith", "contains", "remove_prefix", "find_and_remove_prefix")


def output_name(name: str) -> str:
    """status_item.hpp getOutputName: "/" would split the robot monitor's tree."""
    return name.replace("/", " ")


def remove_leading_chaff(name: str, chaff: str) -> str:
    """status_item.hpp removeLeadingNameChaff, for one chaff value."""
    if not chaff:
        return name
    last = name.rfind("/")
    start = name[:last] + "/"
    if name.find(chaff, last + 1) == last + 1:
        name = name[: last + 1] + name[last + 1 + len(chaff) :]
    if name.find(":", last) == last + 1:
        name = start + name[last + 2 :]
    while name.find(" ", last) == last + 1:
        name = start + name[last + 2 :]
    return name


@dataclass
class GenericAnalyzer:
    path: str
    base_path: str = ""
    regex: list[str] = field(default_factory=list)
    expected: list[str] = field(default_factory=list)
    name: list[str] = field(default_factory=list)
    startswith: list[str] = field(default_factory=list)
    contains: list[str] = field(default_factory=list)
    remove_prefix: list[str] = field(default_factory=list)

    @classmethod
    def from_params(cls, params: dict, base_path: str = "") -> GenericAnalyzer:
        assert params["type"] == "diagnostic_aggregator/GenericAnalyzer"
        for key in MATCH_KEYS:
            if key in params:
                assert isinstance(params[key], list) and all(isinstance(v, str) for v in params[key]), (
                    f"{key} must be a list of strings (read with as_string_array)"
                )
        lists = {key: list(params.get(key, [])) for key in MATCH_KEYS}
        if lists["find_and_remove_prefix"]:
            lists["startswith"] = lists["startswith"] or lists["find_and_remove_prefix"]
            lists["remove_prefix"] = lists["remove_prefix"] or lists["find_and_remove_prefix"]
        del lists["find_and_remove_prefix"]
        analyzer = cls(path=params["path"], base_path=base_path, **lists)
        assert any((analyzer.regex, analyzer.expected, analyzer.name, analyzer.startswith, analyzer.contains)), (
            "not initialized with any way of checking diagnostics"
        )
        return analyzer

    @property
    def full_path(self) -> str:
        path = f"{self.base_path}/{self.path}" if self.base_path not in ("", "/") else self.path
        return path if path.startswith("/") else "/" + path

    def match(self, name: str) -> bool:
        return (
            any(re.fullmatch(r, name) for r in self.regex)
            or name in self.expected
            or name in self.name
            or any(name.startswith(s) for s in self.startswith)
            or any(c in name for c in self.contains)
        )

    def reported_name(self, name: str) -> str:
        shown = f"{self.full_path}/{output_name(name)}"
        for chaff in self.remove_prefix:
            shown = remove_leading_chaff(shown, output_name(chaff))
        return shown


def shipped_analyzers() -> list[GenericAnalyzer]:
    tree = yaml.safe_load(config_path("diagnostic_aggregator.yaml").read_text())
    params = tree["analyzers"]["ros__parameters"]
    base = params.get("path", "")
    return [GenericAnalyzer.from_params(value, base) for value in params.values() if isinstance(value, dict)]


def test_the_model_does_what_the_generic_analyzer_documentation_shows() -> None:
    """generic_analyzer.hpp's example: find_and_remove_prefix hokuyo_node under path Hokuyo."""
    hokuyo = GenericAnalyzer.from_params(
        {"type": "diagnostic_aggregator/GenericAnalyzer", "path": "Hokuyo", "find_and_remove_prefix": ["hokuyo_node"]}
    )
    for task in ("Connection Status", "Frequency Status", "Driver Status"):
        assert hokuyo.match(f"hokuyo_node: {task}")
        assert hokuyo.reported_name(f"hokuyo_node: {task}") == f"/Hokuyo/{task}"
    assert not hokuyo.match("laser: hokuyo_node")
    motors = GenericAnalyzer.from_params(
        {"type": "diagnostic_aggregator/GenericAnalyzer", "path": "Motors", "contains": ["/motor"]},
        base_path="Aggregation",
    )
    assert motors.match("/arms/left/motor") and not motors.match("/sensors/left/cam")
    assert motors.full_path == "/Aggregation/Motors"
    with pytest.raises(AssertionError, match="list of strings"):
        GenericAnalyzer.from_params({"type": "diagnostic_aggregator/GenericAnalyzer", "path": "X", "startswith": "x"})


def test_the_shipped_analyzers_parse_and_name_the_validation_group() -> None:
    (validation,) = shipped_analyzers()
    assert validation.full_path == "/Validation"
    assert set(validation.expected) == {VALIDATION, INPUTS}


def test_every_status_the_node_publishes_is_grouped_under_validation(tmp_path) -> None:
    """Both statuses come in every array, the 1 Hz STALE republish included: collect names from a few."""
    with node_and_probe(None, log=tmp_path / "node.log", name="probe_aggregator") as probe:
        probe.wait(lambda: len(probe.diagnostics) >= 2, ANSWER_TIMEOUT_S, "two diagnostic arrays")
        names = {status.name for array in probe.diagnostics for status in array.status}
    assert names == {VALIDATION, INPUTS}
    analyzers = shipped_analyzers()
    for name in names:
        matched = [a for a in analyzers if a.match(name)]
        assert [a.path for a in matched] == ["Validation"], name
    (validation,) = analyzers
    assert {validation.reported_name(n) for n in names} == {"/Validation/road validation", "/Validation/inputs"}
    assert set(validation.expected) <= names, "an expected status the node does not publish would show as missing"
