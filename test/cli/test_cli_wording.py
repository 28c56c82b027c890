"""The library says things in its own terms; the command line words them: flags for parameters, its name on warnings."""

from __future__ import annotations

import logging

import pytest

from mapval_ros import cli
from mapval_ros.errors import ParameterError
from mapval_ros.synth.generate import synthesize


def test_a_library_parameter_error_names_the_value_as_the_library_does(tmp_path):
    with pytest.raises(ParameterError) as caught:
        synthesize(tmp_path / "root", frames=0)
    assert str(caught.value) == "frames must be at least 1, got 0" and caught.value.parameter == "frames"


def test_the_command_line_names_it_by_its_flag(tmp_path, capsys):
    assert cli.main(["synth", "--out", str(tmp_path / "root"), "--frames", "0"]) == 2
    assert capsys.readouterr().err == "mapval synth: error: --frames must be at least 1, got 0\n"


def test_library_warnings_are_the_commands_lines_on_stderr_while_it_runs(capsys):
    log = logging.getLogger("mapval_ros.study.run")
    with cli._library_warnings("mapval study"):
        log.warning("stopped by %s", "SIGTERM")
        log.info("not said")
    log.warning("after the command: not its line")
    err = capsys.readouterr().err
    assert err.startswith("mapval study: warning: stopped by SIGTERM\n") and "not said" not in err
    assert "mapval study: warning: after" not in err
