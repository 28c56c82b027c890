"""The library says things in its own terms; the command line words them: flags for parameters, its name on warnings."""

from __future__ import annotations

import argparse
import logging

import pytest

from mapval_ros import cli
from mapval_ros.bag.options import ConvertOptions
from mapval_ros.errors import ConfigError, ParameterError, Worded
from mapval_ros.study.store import FILE, ResultStore
from mapval_ros.synth.generate import synthesize


def test_a_library_parameter_error_names_the_value_as_the_library_does(tmp_path):
    with pytest.raises(ParameterError) as caught:
        synthesize(tmp_path / "root", frames=0)
    assert str(caught.value) == "frames must be at least 1, got 0" and caught.value.parameter == "frames"


def test_the_command_line_names_it_by_its_flag(tmp_path, capsys):
    assert cli.main(["synth", "--out", str(tmp_path / "root"), "--frames", "0"]) == 2
    assert capsys.readouterr().err == "mapval synth: error: --frames must be at least 1, got 0\n"


def test_an_option_of_the_converter_is_its_field_in_the_library_and_its_flag_on_the_command_line(tmp_path, capsys):
    with pytest.raises(ParameterError, match="^rate must be a positive number of frames per second, got 0.0$"):
        ConvertOptions(out=tmp_path / "bags", rate=0.0)
    assert cli.main(["convert", "--cityscapes", str(tmp_path), "--out", str(tmp_path / "bags"), "--rate", "0"]) == 2
    said = "--rate must be a positive number of frames per second, got 0.0"
    assert capsys.readouterr().err == f"mapval convert: error: {said}\n"


def test_an_error_names_the_parameters_that_would_set_it_right_by_the_library_names(tmp_path):
    (tmp_path / FILE).write_text("")
    with pytest.raises(ConfigError) as caught:
        ResultStore.refuse_taken(tmp_path, resume=False)
    said = f"{tmp_path} already holds the frames of a study ({FILE}): pass resume to continue it, or give another out"
    assert str(caught.value) == said and caught.value.parameters == ("resume", "out")
    worded = caught.value.worded({"resume": "--resume", "out": "--out"})
    assert worded == said.replace("pass resume", "pass --resume").replace("another out", "another --out")


def test_library_warnings_are_the_commands_lines_on_stderr_while_it_runs(capsys):
    log = logging.getLogger("mapval_ros.study.run")
    with cli._library_warnings("mapval study"):
        log.warning("stopped by %s", "SIGTERM")
        log.info("not said")
    log.warning("after the command: not its line")
    err = capsys.readouterr().err
    assert err.startswith("mapval study: warning: stopped by SIGTERM\n") and "not said" not in err
    assert "mapval study: warning: after" not in err


def test_a_warning_that_names_a_parameter_says_the_library_name_and_on_the_command_line_the_flag(capsys):
    log = logging.getLogger("mapval_ros.study.run")
    said = Worded("stopped: run again with {resume} to finish", ("resume",))
    assert str(said) == "stopped: run again with resume to finish"
    with cli._library_warnings("mapval study", argparse.Namespace(resume=False)):
        log.warning(said)
    assert capsys.readouterr().err == "mapval study: warning: stopped: run again with --resume to finish\n"
